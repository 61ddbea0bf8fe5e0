// soak: the long run of common/soak.h. The fused Detector, the chain and the fpga backend (the
// emulated device, with its fault injection) in this process's nodelet manager, fed the flight's
// frames in a loop with bad messages interleaved; reports resident memory, descriptors and threads
// every --report-every frames and fails on growth, on any change of the detections against the
// first loop's, or on a fault that was not counted. Needs a ROS master (`make soak` starts one).
//   soak [--frames N] [--report-every N] [--fault-every N] [--backends fused,chain,fpga]
//        [--bag FLIGHT.bag | --render N [--start S] [--seed N]] [--max-rss-growth-mb MB]
//        [--threads N]
// Without --bag it renders --render frames (default 60) of the built-in flight from --start
// (default 4 s, past the take-off: 5-13 tags a frame). Exit status: 0 passed, 1 failed, 2 usage.
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include <ros/ros.h>

#include "ros_tools/flight_bag.h"
#include "ros_tools/flight_scenario.h"
#include "ros_tools/soak.h"

using namespace ravven_tag;

namespace {

constexpr const char* kTool = "soak";

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "soak", ros::init_options::AnonymousName);
  soak::SoakOptions opt;
  std::string bag_path;
  int render = 60;
  flight::FlightSpec spec;
  spec.start_s = 4.0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const auto value = [&](const char* what) -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s: %s needs a value\n", kTool, what);
        std::exit(2);
      }
      return argv[++i];
    };
    std::string error;
    if (a == "--frames") {
      opt.frames = std::atol(value("--frames").c_str());
    } else if (a == "--report-every") {
      opt.report_every = std::atol(value("--report-every").c_str());
    } else if (a == "--fault-every") {
      opt.fault_every = std::atoi(value("--fault-every").c_str());
    } else if (a == "--backends") {
      opt.backends = split(value("--backends"));
    } else if (a == "--bag") {
      bag_path = value("--bag");
    } else if (a == "--render") {
      render = std::atoi(value("--render").c_str());
    } else if (a == "--max-rss-growth-mb") {
      opt.max_rss_growth_mb = std::atof(value("--max-rss-growth-mb").c_str());
    } else if (a == "--threads") {
      opt.threads = std::atoi(value("--threads").c_str());
    } else if (a == "--start" || a == "--seed" || a == "--seconds") {
      if (!flight::parseFlightFlag(a, value(a.c_str()), &spec, &error)) {
        std::fprintf(stderr, "%s: %s\n", kTool, error.c_str());
        return 2;
      }
    } else {
      std::fprintf(stderr, "%s: unknown option %s (see the top of ros_tools/soak_main.cpp)\n", kTool, a.c_str());
      return 2;
    }
  }
  if (opt.frames < 1 || opt.report_every < 1 || render < 1) {
    std::fprintf(stderr, "%s: --frames, --report-every and --render must be >= 1\n", kTool);
    return 2;
  }
  std::vector<sensor_msgs::ImageConstPtr> frames;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  if (!bag_path.empty()) {
    flight::FlightBag bag;
    const Status st = flight::readFlightBag(bag_path, "", true, &bag);
    if (!st.ok()) {
      std::fprintf(stderr, "%s: %s: %s\n", kTool, bag_path.c_str(), st.message.c_str());
      return 1;
    }
    for (const auto& img : bag.images)
      if (img) frames.push_back(img);
    if (!bag.infos.empty() && bag.infos[0]) {
      fx = bag.infos[0]->K[0];
      fy = bag.infos[0]->K[4];
      cx = bag.infos[0]->K[2];
      cy = bag.infos[0]->K[5];
    }
  } else {
    spec.seconds = render / spec.rate_hz + 1.0;
    for (int i = 0; i < render; ++i) {
      cv::Mat image;
      flight::FrameTruth truth;
      const Status st = flight::renderFrame(spec, i, &image, &truth);
      if (!st.ok()) {
        std::fprintf(stderr, "%s: rendering frame %d: %s\n", kTool, i, st.message.c_str());
        return 1;
      }
      frames.push_back(flight::imageMsg(image, truth.stamp_s));
    }
    fx = spec.camera.fx;
    fy = spec.camera.fy;
    cx = spec.camera.cx;
    cy = spec.camera.cy;
  }
  if (!ros::master::check()) {
    std::fprintf(stderr, "%s: no ROS master (start roscore, or use `make soak`)\n", kTool);
    return 1;
  }
  const soak::SoakReport report = soak::runSoak(opt, frames, fx, fy, cx, cy);
  std::fputs(soak::formatReport(report).c_str(), stdout);
  return report.ok() ? 0 : 1;
}
