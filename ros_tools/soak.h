// The soak run (soak tool, rostest soak, `make soak`): the fused Detector, the chain and the fpga
// backend (FpgaFrontend on the emulated device) loaded into this process's one nodelet manager,
// fed the same frames in a loop for a long time, with bad input interleaved, and watched for
// growth and for change:
//   * resident memory, open file descriptors and threads of the process at the start, every
//     `report_every` frames and at the end; from the first report on, memory must stay within
//     `max_rss_growth_mb` and descriptors and threads must not grow;
//   * every frame's detections (ids and corners, bit for bit) against the first loop's, per
//     backend; frames a fault was injected into (the fpga backend's) are not compared;
//   * faults: every `fault_every` frames one of: a bad image message (wrong encoding, too small,
//     step shorter than a row, data shorter than step x height) between two good frames, bits
//     flipped in the device's next segment list, the list truncated, or a frame the device
//     swallows (a stall); each bad message must be counted by the fused Detector and the chain's
//     Preprocess ("frames dropped"), each damaged list by FpgaFrontend ("corrupt frames").
// Lockstep: frame k is published once every backend answered frame k - 1 (the fpga backend one
// frame later), so no frame is dropped for load and the detections can be compared.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <sensor_msgs/Image.h>

namespace ravven_tag {
namespace soak {

struct SoakOptions {
  long frames = 100000;
  long report_every = 10000;
  int fault_every = 97;          // 0: no faults
  double max_rss_growth_mb = 2.0;
  double answer_timeout_s = 10.0;
  int threads = 2;               // ~threads of every nodelet
  std::vector<std::string> backends = {"fused", "chain", "fpga"};
  double tag_size = 0.16;
  std::vector<std::string> families = {"tag36h11"};
};

struct ProcessSample {
  long frame = 0;
  double rss_mb = 0;
  int fds = 0;
  int threads = 0;
};

struct SoakReport {
  std::vector<ProcessSample> samples;  // start, every report_every frames, end
  long frames = 0;                     // frames published (good ones)
  long compared = 0, mismatched = 0, missed = 0;  // per backend frames, summed
  long bad_messages = 0, list_faults = 0, stalls = 0;
  long dropped_fused = 0, dropped_chain = 0, corrupt_fpga = 0;  // as the diagnostics count them
  std::vector<std::string> failures;  // empty: passed
  bool ok() const { return failures.empty(); }
};

// Reads /proc/self: VmRSS, open descriptors, threads.
ProcessSample sampleProcess(long frame);

// Runs the soak over `frames` (mono8 camera images of one size, looped) with camera_info from
// fx, fy, cx, cy. Needs a ROS master (ros::init done). Prints progress to stderr.
SoakReport runSoak(const SoakOptions& options, const std::vector<sensor_msgs::ImageConstPtr>& frames, double fx,
                   double fy, double cx, double cy);

// The report as text (one line per sample, then the totals and the failures).
std::string formatReport(const SoakReport& report);

}  // namespace soak
}  // namespace ravven_tag
