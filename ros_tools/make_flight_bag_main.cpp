// make_flight_bag: renders the synthetic flight (common/flight_scenario.h) into a rosbag with its
// ground truth tf (common/flight_bag.h, docs/flight_bag.md), or, with --live, publishes it as a
// camera driver would (the flight rostests' 60 Hz source). docs/design.md "Measuring": rosbags through
// the real chain.
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <ros/ros.h>

#include "ros_tools/flight_bag.h"

namespace {

void usage(FILE* f) {
  std::fprintf(f,
               "usage: rosrun ravven_tag make_flight_bag OUT.bag [--seconds S] [--start S] [--seed N]\n"
               "                                         [--supersample N] [--no-compress] [--png DIR]\n"
               "                                         [--map FILE]\n"
               "       rosrun ravven_tag make_flight_bag --live [--seconds S] [--start S] [--seed N]\n"
               "                                         [--rate HZ] [--loops N]\n"
               "Renders a deterministic synthetic flight: a 752x480 mono8 camera at 60 Hz over a\n"
               "floor of 9x6 tag36h11 tags (0.16 m, 0.5 m apart, ids 0..53): a face-on hover, a\n"
               "climb with yaw and tilt, a fast blurred pass, a high climb, light changes. Default\n"
               "15 s (900 frames, ~330 MB raw, LZ4-compressed chunks). The bag holds\n"
               "/camera/image_raw, /camera/camera_info, /tf (map -> camera, ground truth) and\n"
               "/tf_static (map -> tag_<id>). Progress on stderr. --png DIR also writes one frame a\n"
               "second as DIR/flight_<frame>.png (to look at). The floor's tag map (docs/tag_map.md,\n"
               "native format, for the Localizer) is written beside the bag as OUT_map.yaml\n"
               "(OUT.bag -> OUT_map.yaml), or to --map FILE; --map FILE without OUT.bag writes the map only.\n"
               "--live: needs a ROS master; renders the frames first, then publishes `image` and\n"
               "`camera_info` (remappable) at --rate (default 60) stamped with the current time,\n"
               "--loops times (0 = until shut down, the default).\n");
}

bool parseNumber(const std::string& s, double* v) {
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return !s.empty() && *end == '\0';
}

int runLive(const ravven_tag::flight::FlightSpec& spec, double rate_hz, int loops) {
  using namespace ravven_tag::flight;
  ros::NodeHandle nh;
  const int frames = frameCount(spec);
  std::vector<cv::Mat> images;
  for (int i = 0; i < frames && ros::ok(); ++i) {
    cv::Mat image;
    FrameTruth truth;
    ravven_tag::Status st = renderFrame(spec, i, &image, &truth);
    if (!st.ok()) {
      std::fprintf(stderr, "make_flight_bag: frame %d: %s\n", i, st.toString().c_str());
      return 1;
    }
    images.push_back(image);
  }
  ros::Publisher image_pub = nh.advertise<sensor_msgs::Image>("image", 5);
  ros::Publisher info_pub = nh.advertise<sensor_msgs::CameraInfo>("camera_info", 5);
  std::fprintf(stderr, "make_flight_bag: %d frames rendered, publishing at %.1f Hz\n", frames, rate_hz);
  ros::WallRate rate(rate_hz);
  for (int loop = 0; (loops == 0 || loop < loops) && ros::ok(); ++loop) {
    for (int i = 0; i < frames && ros::ok(); ++i) {
      const double stamp = ros::Time::now().toSec();
      // Camera info first: a detector that pairs the two then has it when the image arrives.
      info_pub.publish(cameraInfoMsg(spec, stamp));
      image_pub.publish(imageMsg(images[i], stamp));
      rate.sleep();
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // ros::init strips remapping arguments (image:=...) before the flags are read.
  ros::init(argc, argv, "make_flight_bag", ros::init_options::AnonymousName);
  ravven_tag::flight::FlightSpec spec;
  std::string out, png_dir, map_path;
  bool live = false, compress = true;
  double rate_hz = 60.0;
  int loops = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      usage(stdout);
      return 0;
    } else if (a == "--live") {
      live = true;
    } else if (a == "--no-compress") {
      compress = false;
    } else if (a == "--map") {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "make_flight_bag: --map needs a file\n");
        return 2;
      }
      map_path = argv[++i];
    } else if (a == "--png") {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "make_flight_bag: --png needs a directory\n");
        return 2;
      }
      png_dir = argv[++i];
    } else if (a == "--seconds" || a == "--start" || a == "--seed" || a == "--supersample" ||
               a == "--rate" || a == "--loops") {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "make_flight_bag: %s needs a value\n", a.c_str());
        return 2;
      }
      const std::string v = argv[++i];
      std::string error;
      double x = 0.0;
      if (a == "--rate") {
        if (!parseNumber(v, &x) || !(x > 0.0) || x > 10000.0) {
          std::fprintf(stderr, "make_flight_bag: --rate must be in (0, 10000]\n");
          return 2;
        }
        rate_hz = x;
      } else if (a == "--loops") {
        if (!parseNumber(v, &x) || x < 0.0 || x > 1e6) {
          std::fprintf(stderr, "make_flight_bag: --loops must be >= 0\n");
          return 2;
        }
        loops = static_cast<int>(x);
      } else if (!ravven_tag::flight::parseFlightFlag(a, v, &spec, &error)) {
        std::fprintf(stderr, "make_flight_bag: %s\n", error.c_str());
        return 2;
      }
    } else if (!a.empty() && a[0] == '-') {
      std::fprintf(stderr, "make_flight_bag: unknown option %s\n", a.c_str());
      usage(stderr);
      return 2;
    } else if (out.empty()) {
      out = a;
    } else {
      std::fprintf(stderr, "make_flight_bag: one output bag only\n");
      return 2;
    }
  }
  if (live) return runLive(spec, rate_hz, loops);
  if (out.empty() && !map_path.empty()) {
    // The map alone (for a bag written before the maps were).
    const ravven_tag::Status map_st = ravven_tag::flight::writeFlightMap(spec, map_path);
    if (!map_st.ok()) {
      std::fprintf(stderr, "make_flight_bag: %s\n", map_st.toString().c_str());
      return 1;
    }
    std::fprintf(stderr, "make_flight_bag: wrote the tag map %s\n", map_path.c_str());
    return 0;
  }
  if (out.empty()) {
    usage(stderr);
    return 2;
  }

  const auto start = ros::WallTime::now();
  int visible_sum = 0;
  double blur_max = 0.0;
  ravven_tag::Status st = ravven_tag::flight::writeFlightBag(
      spec, out, compress, [&](const ravven_tag::flight::FrameTruth& t, const cv::Mat& image, int frames) {
        if (!png_dir.empty() && t.index % static_cast<int>(spec.rate_hz) == 0) {
          char name[64];
          std::snprintf(name, sizeof(name), "/flight_%04d.png", t.index);
          if (!cv::imwrite(png_dir + name, image)) {
            std::fprintf(stderr, "make_flight_bag: cannot write %s%s\n", png_dir.c_str(), name);
          }
        }
        visible_sum += static_cast<int>(t.visible_ids.size());
        blur_max = std::max(blur_max, t.blur_px);
        if (t.index % 60 == 0 || t.index + 1 == frames) {
          const Eigen::Vector3d p = t.map_from_camera.translation();
          std::fprintf(stderr,
                       "make_flight_bag: frame %4d/%d t=%5.2f s  camera (%5.2f %5.2f %4.2f) m  "
                       "%2zu tags in view  smear %4.1f px  gain %.2f\n",
                       t.index + 1, frames, t.t_s, p.x(), p.y(), p.z(), t.visible_ids.size(),
                       t.blur_px, t.gain);
        }
      });
  if (!st.ok()) {
    std::fprintf(stderr, "make_flight_bag: %s\n", st.toString().c_str());
    return 1;
  }
  if (map_path.empty()) map_path = ravven_tag::flight::flightMapPath(out);
  st = ravven_tag::flight::writeFlightMap(spec, map_path);
  if (!st.ok()) {
    std::fprintf(stderr, "make_flight_bag: %s\n", st.toString().c_str());
    return 1;
  }
  std::fprintf(stderr, "make_flight_bag: wrote the tag map %s\n", map_path.c_str());
  const int frames = ravven_tag::flight::frameCount(spec);
  std::fprintf(stderr,
               "make_flight_bag: wrote %s: %d frames (%.1f s at %.0f Hz), %.1f tags fully in view "
               "per frame, max smear %.1f px, %.1f s\n",
               out.c_str(), frames, frames / spec.rate_hz, spec.rate_hz,
               static_cast<double>(visible_sum) / frames, blur_max,
               (ros::WallTime::now() - start).toSec());
  return 0;
}
