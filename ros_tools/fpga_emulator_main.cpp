// fpga_emulator: the FPGA front end without the FPGA (docs/design.md "FPGA backend"; thesis 4.3,
// Table 7.1). Runs the bit-exact model of stages 1-5 through EmulatedDevice
// (include/ravven_tag/fpga/emulated_device.h) on camera images and writes each frame into the
// emulated device file (register page + ring of N buffers), which ravven_tag/FpgaFrontend reads
// with ~source:=file, exactly as it reads the bitstream's buffers on the Zynq. The control
// registers the nodelet writes (dynamic_reconfigure) are latched by the device at the next frame.
// Each buffer carries its camera stamp (BUFFER_STAMP, register_map.h).
//
//   rosrun ravven_tag fpga_emulator [options]          subscribes `image` (remap it)
//   rosrun ravven_tag fpga_emulator --bag FILE [--topic T] [--rate max|camera] [--loop]
// Options: --device FILE (default /tmp/ravven_fpga), --buffers N (1..16, default 4),
//   --stride-pad W (words of VDMA line padding), --basic (thesis records without the blob
//   features), --lists-after-pixels (list layout 1, as the RTL writes it: each frame's lists after
//   its own pixel words; docs/stream_format.md section 11), --rtl (the Verilated RTL of hw/rtl
//   writes the file instead of the C++ model: frames through its AXI4-Stream input, the host's
//   control registers through its AXI4-Lite page, its words and lists into the ring; list layout
//   1, mono8 at the layout it was built for, no list faults; hw/sim/rtl_device.h), faults: --stall-after N --stall-frames M (swallow frames N .. N+M-1),
//   --flip-every K --flip-bits B (B bits of every K-th list), --truncate-every K --truncate-to W.
// Faults at run time (tests): std_msgs/String on ~fault: "stall 1", "stall 0", "flip B",
//   "flip_any B" (any bit, check words too), "truncate W". Published: ~frames (std_msgs/UInt32,
//   the frame counter of each written frame).
//
// The device file is created on the first image (its size), under a temporary name and renamed
// into place, so that a reader still mapping an older file is never cut short (SIGBUS).
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <ros/ros.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/String.h>
#include <std_msgs/UInt32.h>

#include "common/ros_conversions.h"
#include "ravven_tag/fpga/emulated_device.h"
#ifdef RAVVEN_WITH_RTL
#include "rtl_device.h"
#endif

namespace ravven_tag {
namespace {

struct EmulatorArgs {
  std::string device = "/tmp/ravven_fpga";
  std::string bag;
  std::string topic;  // bag: empty = every sensor_msgs/Image topic
  bool rate_max = false;
  bool loop = false;
  int buffers = 4;
  int stride_pad = 0;
  bool basic = false;
  bool after_pixels = false;
  bool rtl = false;
  long stall_after = -1, stall_frames = 0;
  long flip_every = 0, flip_bits = 1;
  long truncate_every = 0, truncate_to = 0;
};

class Emulator {
 public:
  explicit Emulator(const EmulatorArgs& args) : args_(args) {}

  void setFramesPublisher(const ros::Publisher& pub) { frames_pub_ = pub; }

  // One camera image through the device. Errors are logged; the emulator keeps running.
  void onImage(const sensor_msgs::Image& msg) {
    std::lock_guard<std::mutex> lock(mutex_);
    PixelFormat format;
    ImageView<const uint8_t> in;
    Status st = imageView(msg, &format, &in);
    if (!st.ok()) {
      ROS_ERROR_THROTTLE(1.0, "fpga_emulator: image refused: %s", st.message.c_str());
      return;
    }
    if (!device_ && !haveRtl()) {
      st = create(in.width, in.height);
      if (!st.ok()) {
        ROS_ERROR_THROTTLE(1.0, "fpga_emulator: %s", st.message.c_str());
        return;
      }
    }
    scheduledFaults();
    bool written = false;
    uint32_t counter = 0;
#ifdef RAVVEN_WITH_RTL
    if (rtl_) {
      rtl::RtlFrameReport rep;
      st = rtl_->writeFrame(in, format, &rep, msg.header.stamp.toNSec());
      written = rep.written;
      counter = rep.frame_counter;
      if (written) ROS_DEBUG("fpga_emulator: RTL frame %u, %llu clocks", counter, static_cast<unsigned long long>(rep.clocks));
    } else
#endif
    {
      fpga::EmulatedFrameReport rep;
      st = device_->writeFrame(in, format, &rep, msg.header.stamp.toNSec());
      written = rep.written;
      counter = rep.frame_counter;
    }
    ++images_;
    if (!st.ok()) {
      ROS_ERROR_THROTTLE(1.0, "fpga_emulator: frame refused: %s", st.message.c_str());
      return;
    }
    if (written) {
      std_msgs::UInt32 n;
      n.data = counter;
      frames_pub_.publish(n);
    }
  }

  void onFault(const std_msgs::String& msg) {
    std::lock_guard<std::mutex> lock(mutex_);
    char what[32] = {0};
    long value = 0;
    if (std::sscanf(msg.data.c_str(), "%31s %ld", what, &value) != 2 || value < 0) {
      ROS_ERROR("fpga_emulator: fault '%s' not understood (stall 0|1, flip B, flip_any B, truncate W)",
                msg.data.c_str());
      return;
    }
    const std::string w = what;
    if (w == "stall") {
      stalled_ = value != 0;
      setStalled(stalled_);
    } else if (args_.rtl) {
      ROS_ERROR("fpga_emulator: --rtl takes no list faults ('%s')", w.c_str());
      return;
    } else if (w == "flip" || w == "flip_any") {
      pending_flip_ = static_cast<int>(value);
      pending_flip_any_ = w == "flip_any";
    } else if (w == "truncate") {
      pending_truncate_ = value;
    } else {
      ROS_ERROR("fpga_emulator: unknown fault '%s'", w.c_str());
      return;
    }
    ROS_INFO("fpga_emulator: fault %s %ld", w.c_str(), value);
  }

  long images() const { return images_; }

 private:
  bool haveRtl() const {
#ifdef RAVVEN_WITH_RTL
    return rtl_ != nullptr;
#else
    return false;
#endif
  }

  void setStalled(bool stalled) {
    if (device_) device_->setStalled(stalled);
#ifdef RAVVEN_WITH_RTL
    if (rtl_) rtl_->setStalled(stalled);
#endif
  }

  Status create(int width, int height) {
    if (args_.rtl) return createRtl(width, height);
    fpga::EmulatedDeviceOptions o;
    o.stride_words = args_.stride_pad > 0 ? width + args_.stride_pad : 0;
    o.record_format = args_.basic ? fpga::SegmentRecordFormat::kBasic : fpga::SegmentRecordFormat::kWithFeatures;
    if (args_.after_pixels) {
      // the regions hold the library's default capacity (4096), as the RTL's
      o.list_layout = fpga::ListLayout::kAfterPixels;
      o.initial.segmenter.segment_capacity = kDefaultSegmentCapacity;
    }
    const std::string tmp = args_.device + ".tmp";
    Status st = fpga::EmulatedDevice::create(tmp, width, height, args_.buffers, &device_, o);
    if (!st.ok()) return st;
    if (std::rename(tmp.c_str(), args_.device.c_str()) != 0) {
      device_.reset();
      return Status::Error(StatusCode::kIoError, "cannot rename " + tmp + " to " + args_.device);
    }
    device_->setStalled(stalled_);
    ROS_INFO("fpga_emulator: %dx%d, %d buffers, %s in %s", width, height, args_.buffers,
             args_.after_pixels ? "lists after the pixel words" : args_.basic ? "basic records" : "extended records",
             args_.device.c_str());
    return Status::Ok();
  }

  Status createRtl(int width, int height) {
#ifdef RAVVEN_WITH_RTL
    const std::string tmp = args_.device + ".tmp";
    Status st = rtl::RtlDevice::create(tmp, width, height, args_.buffers, &rtl_);
    if (!st.ok()) return st;
    if (std::rename(tmp.c_str(), args_.device.c_str()) != 0) {
      rtl_.reset();
      return Status::Error(StatusCode::kIoError, "cannot rename " + tmp + " to " + args_.device);
    }
    rtl_->setStalled(stalled_);
    ROS_INFO("fpga_emulator: the RTL (hw/rtl, Verilated), %dx%d, %d buffers, lists after the pixel words in %s",
             width, height, args_.buffers, args_.device.c_str());
    return Status::Ok();
#else
    (void)width;
    (void)height;
    return Status::Error(StatusCode::kInvalidArgument, "--rtl: this fpga_emulator was built without Verilator");
#endif
  }

  // The command-line faults, by image number (counted whether or not the device writes it).
  void scheduledFaults() {
    const long n = images_;
    if (args_.stall_after >= 0) {
      const bool in_window = n >= args_.stall_after && n < args_.stall_after + args_.stall_frames;
      setStalled(stalled_ || in_window);
    }
    if (!device_) return;  // the RTL: stalls only
    if (args_.flip_every > 0 && n % args_.flip_every == args_.flip_every - 1) {
      device_->flipBitsInNextList(static_cast<int>(args_.flip_bits), static_cast<uint64_t>(n));
    }
    if (args_.truncate_every > 0 && n % args_.truncate_every == args_.truncate_every - 1) {
      device_->truncateNextList(static_cast<std::size_t>(args_.truncate_to));
    }
    if (pending_flip_ > 0) {
      device_->flipBitsInNextList(pending_flip_, static_cast<uint64_t>(n) + 77,
                                  pending_flip_any_ ? fpga::BitFlipTarget::kListAnyBit
                                                    : fpga::BitFlipTarget::kListPayload);
      pending_flip_ = 0;
    }
    if (pending_truncate_ >= 0) {
      device_->truncateNextList(static_cast<std::size_t>(pending_truncate_));
      pending_truncate_ = -1;
    }
  }

  EmulatorArgs args_;
  std::mutex mutex_;
  std::unique_ptr<fpga::EmulatedDevice> device_;
#ifdef RAVVEN_WITH_RTL
  std::unique_ptr<rtl::RtlDevice> rtl_;
#endif
  ros::Publisher frames_pub_;
  long images_ = 0;
  bool stalled_ = false;
  int pending_flip_ = 0;
  bool pending_flip_any_ = false;
  long pending_truncate_ = -1;
};

void usage() {
  std::fprintf(stderr,
               "usage: fpga_emulator [--device FILE] [--buffers N] [--stride-pad W] [--basic | --lists-after-pixels | --rtl]\n"
               "                     [--bag FILE [--topic T] [--rate max|camera] [--loop]]\n"
               "                     [--stall-after N --stall-frames M] [--flip-every K --flip-bits B]\n"
               "                     [--truncate-every K --truncate-to W]\n"
               "Without --bag it subscribes `image`. Faults at run time: ~fault (std_msgs/String).\n");
}

bool parseArgs(const std::vector<std::string>& a, EmulatorArgs* out) {
  for (std::size_t i = 0; i < a.size(); ++i) {
    const std::string& k = a[i];
    auto value = [&](std::string* v) {
      if (i + 1 >= a.size()) return false;
      *v = a[++i];
      return true;
    };
    auto number = [&](long* v, long lo, long hi) {
      std::string s;
      if (!value(&s)) return false;
      char* end = nullptr;
      const long x = std::strtol(s.c_str(), &end, 10);
      if (end == s.c_str() || *end != '\0' || x < lo || x > hi) return false;
      *v = x;
      return true;
    };
    long n = 0;
    std::string rate;
    bool ok = true;
    if (k == "--device") ok = value(&out->device);
    else if (k == "--bag") ok = value(&out->bag);
    else if (k == "--topic") ok = value(&out->topic);
    else if (k == "--rate") ok = value(&rate) && (rate == "max" || rate == "camera"), out->rate_max = rate == "max";
    else if (k == "--loop") out->loop = true;
    else if (k == "--basic") out->basic = true;
    else if (k == "--lists-after-pixels") out->after_pixels = true;
    else if (k == "--rtl") out->rtl = true;
    else if (k == "--buffers") ok = number(&n, 1, fpga::kMaxBuffers), out->buffers = static_cast<int>(n);
    else if (k == "--stride-pad") ok = number(&n, 0, 4096), out->stride_pad = static_cast<int>(n);
    else if (k == "--stall-after") ok = number(&out->stall_after, 0, 1L << 40);
    else if (k == "--stall-frames") ok = number(&out->stall_frames, 0, 1L << 40);
    else if (k == "--flip-every") ok = number(&out->flip_every, 0, 1L << 40);
    else if (k == "--flip-bits") ok = number(&out->flip_bits, 1, 1L << 20);
    else if (k == "--truncate-every") ok = number(&out->truncate_every, 0, 1L << 40);
    else if (k == "--truncate-to") ok = number(&out->truncate_to, 0, 1L << 30);
    else if (k == "-h" || k == "--help") return false;
    else {
      std::fprintf(stderr, "fpga_emulator: unknown option %s\n", k.c_str());
      return false;
    }
    if (!ok) {
      std::fprintf(stderr, "fpga_emulator: bad value for %s\n", k.c_str());
      return false;
    }
  }
  if (out->rtl && (out->basic || out->stride_pad != 0 || out->flip_every != 0 || out->truncate_every != 0)) {
    std::fprintf(stderr, "fpga_emulator: --rtl writes extended lists after the pixel words without line padding or list faults "
                         "(--basic, --stride-pad, --flip-every, --truncate-every do not apply)\n");
    return false;
  }
#ifndef RAVVEN_WITH_RTL
  if (out->rtl) {
    std::fprintf(stderr, "fpga_emulator: --rtl: built without Verilator (install verilator and rebuild)\n");
    return false;
  }
#endif
  return true;
}

// Plays the bag's images through the emulator, at the camera's pace (from the header stamps) or
// as fast as possible.
int playBag(const EmulatorArgs& args, Emulator* emu) {
  try {
    do {
      rosbag::Bag bag(args.bag, rosbag::bagmode::Read);
      std::unique_ptr<rosbag::View> view;
      if (args.topic.empty()) {
        view.reset(new rosbag::View(bag, rosbag::TypeQuery("sensor_msgs/Image")));
      } else {
        view.reset(new rosbag::View(bag, rosbag::TopicQuery(args.topic)));
      }
      ros::Time first_stamp;
      ros::WallTime first_wall;
      for (const rosbag::MessageInstance& m : *view) {
        if (!ros::ok()) return 0;
        sensor_msgs::Image::ConstPtr img = m.instantiate<sensor_msgs::Image>();
        if (!img) continue;
        if (!args.rate_max) {
          if (first_stamp.isZero()) {
            first_stamp = img->header.stamp;
            first_wall = ros::WallTime::now();
          }
          const double due = (img->header.stamp - first_stamp).toSec();
          const double now = (ros::WallTime::now() - first_wall).toSec();
          if (due > now) ros::WallDuration(due - now).sleep();
        }
        emu->onImage(*img);
        ros::spinOnce();  // fault commands
      }
    } while (args.loop && ros::ok());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fpga_emulator: %s: %s\n", args.bag.c_str(), e.what());
    return 1;
  }
  std::printf("fpga_emulator: %ld images from %s\n", emu->images(), args.bag.c_str());
  return 0;
}

}  // namespace
}  // namespace ravven_tag

int main(int argc, char** argv) {
  ros::init(argc, argv, "fpga_emulator");
  ravven_tag::EmulatorArgs args;
  std::vector<std::string> rest;
  ros::removeROSArgs(argc, argv, rest);
  if (!ravven_tag::parseArgs(std::vector<std::string>(rest.begin() + 1, rest.end()), &args)) {
    ravven_tag::usage();
    return 2;
  }
  ros::NodeHandle nh, pnh("~");
  ravven_tag::Emulator emu(args);
  emu.setFramesPublisher(pnh.advertise<std_msgs::UInt32>("frames", 10));
  ros::Subscriber fault_sub = pnh.subscribe<std_msgs::String>(
      "fault", 10, [&emu](const std_msgs::String::ConstPtr& m) { emu.onFault(*m); });
  if (!args.bag.empty()) return ravven_tag::playBag(args, &emu);
  ros::Subscriber image_sub = nh.subscribe<sensor_msgs::Image>(
      "image", 5, [&emu](const sensor_msgs::Image::ConstPtr& m) { emu.onImage(*m); });
  ros::spin();
  return 0;
}
