// The RTL behind the device file: the Verilated top of hw/rtl (ravven_frontend) in place of the
// C++ model of EmulatedDevice (include/ravven_tag/fpga/emulated_device.h). It creates the same
// file (register page + ring of buffers, frame_source.h's emulated layout) and, per camera frame,
// does what the Zynq's processing system and DMA do around the core:
//  * the host's writes to the control block of the file's page (the fields, CONTROL,
//    CONFIG_COMMIT, ERROR_CLEAR; FpgaFrontend writes them there) reach the core through its
//    AXI4-Lite port before the frame, fields first and CONFIG_COMMIT last, only when changed, so
//    the core latches them at the frame start as it would on the board;
//  * the frame goes in through s_axis_video (8-bit mono, tuser at the first pixel, tlast at each
//    line's end), one pixel a clock;
//  * the pixel words of m_axis go into the frame's ring buffer line by line (an AXI VDMA S2MM in
//    circular mode over the ring), the beats of m_axis_list at buffer tid, byte offset tuser,
//    their tkeep bytes (the list writer into DDR of hw/README.md);
//  * after the core's publication, its status registers (ERROR_FLAGS, CONFIG_APPLIED, the list
//    counters, TIMESTAMP, the buffer table, LAST_INDEX, FRAME_COUNTER) are read over AXI4-Lite and
//    written into the file's page in the publication order of register_map.h.
// The one thing taken from outside the core: BUFFER_STAMP of the file is the camera's stamp of the
// frame (as EmulatedDevice writes it), where the core's own is its clock counter; a board relates
// the two (docs/register_map.md, stamp table).
//
// The model is Verilated for one layout (RAVVEN_RTL_WIDTH x RAVVEN_RTL_HEIGHT, RAVVEN_RTL_BUFFERS
// buffers; hw/sim/rtl_model.cmake): create() refuses any other. Not thread-safe (one writer).
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "ravven_tag/image.h"
#include "ravven_tag/preprocess.h"
#include "ravven_tag/status.h"

namespace ravven_tag {
namespace rtl {

struct RtlFrameReport {
  bool written = false;        // false: stalled or CONTROL.enable 0 (the core wrote nothing)
  int index = -1;              // ring buffer written
  uint32_t frame_counter = 0;  // its publication (the core's FRAME_COUNTER)
  uint64_t clocks = 0;         // clocks from the frame's first pixel to its publication
  uint32_t list_beats = 0;     // m_axis_list beats written into the buffer
};

class RtlDevice {
 public:
  // The layout the model was Verilated for.
  static int modelWidth();
  static int modelHeight();
  static int modelBuffers();

  // Creates (or truncates) `path` for `buffers` frames of width x height (the model's layout
  // only), resets the core and writes its register page into the file, with CONTROL.enable set
  // (the emulator starts streaming, as EmulatedDevice does).
  static Status create(const std::string& path, int width, int height, int buffers, std::unique_ptr<RtlDevice>* out);
  RtlDevice(const RtlDevice&) = delete;
  RtlDevice& operator=(const RtlDevice&) = delete;
  ~RtlDevice();

  // One frame through the core (mono8 only: the core is built with an 8-bit video input).
  // Stalled: Ok, nothing done. A frame of another size or format is kInvalidArgument (nothing
  // sent); a core that stops writing or does not publish is kTimeout, a list beat outside its
  // buffer kOutOfRange (not written).
  Status writeFrame(ImageView<const uint8_t> in, PixelFormat format, RtlFrameReport* report,
                    uint64_t capture_stamp_ns);
  void setStalled(bool stalled) { stalled_ = stalled; }

 private:
  struct Impl;
  RtlDevice();
  std::unique_ptr<Impl> impl_;
  bool stalled_ = false;
};

}  // namespace rtl
}  // namespace ravven_tag
