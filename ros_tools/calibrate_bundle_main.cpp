// calibrate_bundle: stage 9 `localize`, offline (docs/design.md "Localize"): a tag bundle's layout from
// a rosbag in which its tags are seen together, written as apriltag_ros's tag_bundles YAML
// (include/ravven_tag/bundle_calibration.h does the work; this program only reads the bag).
//
//   rosrun ravven_tag calibrate_bundle BAG --bundle NAME --ids 0,1,2,... --size M [--master ID]
//       [--topic tag_detections] [--camera-info-topic camera_info] [--image-topic TOPIC]
//       [--family tag36h11] [--out FILE]
//
// Input: ravven_tag/TagDetectionArray messages (any backend) + sensor_msgs/CameraInfo. When the
// bag has no detections on --topic but has images (--image-topic, or the bag's only
// sensor_msgs/Image topic), the core Detector (detector.h) is run on them instead. A topic name
// without a leading '/' matches any bag topic that ends with it (e.g. /camera/tag_detections).
#include <ros/time.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "common/ros_conversions.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/bundle_calibration.h"
#include "ravven_tag/detector.h"

namespace {

using namespace ravven_tag;

constexpr const char* kUsage =
    "usage: calibrate_bundle BAG --bundle NAME --ids 0,1,2,... --size M [--master ID]\n"
    "         [--topic tag_detections] [--camera-info-topic camera_info] [--image-topic TOPIC]\n"
    "         [--family tag36h11] [--out FILE]\n"
    "  Calibrates the layout of one tag bundle (every tag's pose in the master tag's frame) from\n"
    "  the ravven_tag/TagDetectionArray messages of a bag (or, when it has none, from its images\n"
    "  through the ravven_tag detector) and writes apriltag_ros's tag_bundles YAML.\n"
    "  --size is the edge of the outer black border in metres, the same for every id; the master\n"
    "  defaults to the lowest id seen. The YAML goes to --out, else to stdout.\n";

struct Args {
  std::string bag, bundle, topic = "tag_detections", info_topic = "camera_info", image_topic, out;
  std::string family = "tag36h11";
  std::vector<int> ids;
  double size = 0;
  int master = -1;
};

bool parseInt(const std::string& s, int* v) {
  char* end = nullptr;
  const long x = std::strtol(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0' || x < 0 || x > 1000000000L) return false;
  *v = static_cast<int>(x);
  return true;
}

// Returns an empty string on success, else the problem.
std::string parseArgs(int argc, char** argv, Args* a) {
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    const auto value = [&](std::string* out) -> bool {
      if (i + 1 >= argc) return false;
      *out = argv[++i];
      return true;
    };
    std::string v;
    if (k == "-h" || k == "--help") return "help";
    if (k.rfind("--", 0) != 0) {
      if (!a->bag.empty()) return "more than one bag given ('" + a->bag + "', '" + k + "')";
      a->bag = k;
      continue;
    }
    if (!value(&v)) return k + " needs a value";
    if (k == "--bundle") {
      a->bundle = v;
    } else if (k == "--ids") {
      std::stringstream ss(v);
      std::string item;
      while (std::getline(ss, item, ',')) {
        int id;
        if (!parseInt(item, &id)) return "--ids: '" + item + "' is not an id (an integer >= 0)";
        a->ids.push_back(id);
      }
    } else if (k == "--size") {
      char* end = nullptr;
      a->size = std::strtod(v.c_str(), &end);
      if (*end != '\0' || !(a->size > 0) || !std::isfinite(a->size))
        return "--size: '" + v + "' is not a size in metres > 0";
    } else if (k == "--master") {
      if (!parseInt(v, &a->master)) return "--master: '" + v + "' is not an id";
    } else if (k == "--topic") {
      a->topic = v;
    } else if (k == "--camera-info-topic") {
      a->info_topic = v;
    } else if (k == "--image-topic") {
      a->image_topic = v;
    } else if (k == "--family") {
      a->family = v;
    } else if (k == "--out") {
      a->out = v;
    } else {
      return "unknown option " + k;
    }
  }
  if (a->bag.empty()) return "no bag given";
  if (a->bundle.empty()) return "--bundle NAME is required";
  if (a->ids.empty()) return "--ids is required (at least two ids)";
  if (!(a->size > 0)) return "--size is required";
  const std::set<int> unique(a->ids.begin(), a->ids.end());
  if (unique.size() != a->ids.size()) return "--ids lists an id twice";
  if (unique.size() < 2) return "--ids: a bundle needs at least two tags";
  if (a->master >= 0 && !unique.count(a->master))
    return "--master " + std::to_string(a->master) + " is not one of --ids";
  return "";
}

// The bag topic `wanted` names: itself when it starts with '/', else the topics ending in
// "/<wanted>". Empty (with *problem set) when none or several do.
std::string resolveTopic(const std::map<std::string, std::string>& topics, const std::string& wanted,
                         const std::string& type, std::string* problem) {
  std::vector<std::string> hits;
  for (const auto& [name, t] : topics) {
    if (t != type) continue;
    const bool match = wanted[0] == '/' ? name == wanted
                                        : name == wanted || (name.size() > wanted.size() &&
                                                             name.compare(name.size() - wanted.size() - 1,
                                                                          std::string::npos, "/" + wanted) == 0);
    if (match) hits.push_back(name);
  }
  if (hits.size() == 1) return hits[0];
  if (hits.empty()) {
    *problem = "no " + type + " topic '" + wanted + "' in the bag";
  } else {
    *problem = "'" + wanted + "' matches several " + type + " topics:";
    for (const auto& h : hits) *problem += " " + h;
    *problem += " (give the full name)";
  }
  return "";
}

std::string topicList(const std::map<std::string, std::string>& topics) {
  std::string s;
  for (const auto& [name, type] : topics) s += "  " + name + " [" + type + "] \n";
  return s.empty() ? "  (none)\n" : s;
}

int fail(const std::string& text) {
  std::cerr << "calibrate_bundle: " << text << "\n";
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  Args args;
  const std::string problem = parseArgs(argc, argv, &args);
  if (problem == "help") {
    std::cout << kUsage;
    return 0;
  }
  if (!problem.empty()) {
    std::cerr << "calibrate_bundle: " << problem << "\n" << kUsage;
    return 2;
  }
  ros::Time::init();

  rosbag::Bag bag;
  try {
    bag.open(args.bag, rosbag::bagmode::Read);
  } catch (const rosbag::BagException& e) {
    return fail("cannot open '" + args.bag + "': " + e.what());
  }
  std::map<std::string, std::string> topics;
  {
    rosbag::View all(bag);
    for (const rosbag::ConnectionInfo* c : all.getConnections()) topics[c->topic] = c->datatype;
  }

  std::string why;
  const std::string info_topic = resolveTopic(topics, args.info_topic, "sensor_msgs/CameraInfo", &why);
  if (info_topic.empty())
    return fail(why + ": the intrinsics are needed (--camera-info-topic). Topics in the bag:\n" +
                topicList(topics));
  std::string why_detections;
  const std::string det_topic =
      resolveTopic(topics, args.topic, "ravven_tag/TagDetectionArray", &why_detections);
  std::string image_topic;
  if (det_topic.empty()) {
    // No detections: the bag's images, through the core detector.
    if (!args.image_topic.empty()) {
      image_topic = resolveTopic(topics, args.image_topic, "sensor_msgs/Image", &why);
      if (image_topic.empty()) return fail(why_detections + ", and " + why + ". Topics in the bag:\n" + topicList(topics));
    } else {
      std::vector<std::string> images;
      for (const auto& [name, type] : topics)
        if (type == "sensor_msgs/Image") images.push_back(name);
      if (images.size() != 1)
        return fail(why_detections + (images.empty() ? ", and no sensor_msgs/Image topic either"
                                                     : ", and several image topics (choose one with --image-topic)") +
                    ". Topics in the bag:\n" + topicList(topics));
      image_topic = images[0];
    }
    std::cerr << "calibrate_bundle: " << why_detections << "; detecting " << args.family << " tags on the images of "
              << image_topic << "\n";
  }

  const std::set<int> wanted(args.ids.begin(), args.ids.end());
  std::unique_ptr<Detector> detector;
  if (!image_topic.empty()) {
    DetectorOptions o;
    o.families = {args.family};
    const Status st = Detector::create(o, &detector);
    if (!st.ok()) return fail("detector: " + st.message);
  }

  CameraIntrinsics camera;
  bool have_camera = false, camera_changed = false;
  std::vector<std::vector<Detection>> frames;
  size_t messages = 0, duplicate_ids = 0, bad_images = 0;
  std::vector<std::string> topics_read = {info_topic, det_topic.empty() ? image_topic : det_topic};
  rosbag::View view(bag, rosbag::TopicQuery(topics_read));
  DetectionResult result;
  for (const rosbag::MessageInstance& m : view) {
    if (m.getTopic() == info_topic) {
      const sensor_msgs::CameraInfoConstPtr info = m.instantiate<sensor_msgs::CameraInfo>();
      CameraIntrinsics c;
      if (!info || !cameraFromInfo(*info, 0, 0, &c).ok()) continue;
      if (have_camera && (c.fx != camera.fx || c.fy != camera.fy || c.cx != camera.cx || c.cy != camera.cy))
        camera_changed = true;
      if (!have_camera) camera = c;
      have_camera = true;
      continue;
    }
    std::vector<Detection> dets;
    if (detector) {
      const sensor_msgs::ImageConstPtr img = m.instantiate<sensor_msgs::Image>();
      PixelFormat format;
      ImageView<const uint8_t> v;
      if (!img || !imageView(*img, &format, &v, false).ok() || !detector->detect(v, format, nullptr, &result).ok()) {
        ++bad_images;
        continue;
      }
      dets = result.detections;
    } else {
      const TagDetectionArrayConstPtr msg = m.instantiate<TagDetectionArray>();
      if (!msg) continue;
      for (const TagDetection& t : msg->detections) {
        if (t.id.empty()) continue;
        Detection d;
        d.family = t.family;
        d.id = t.id[0];
        d.hamming = t.hamming;
        d.decision_margin = t.decision_margin;
        for (size_t k = 0; k < 4; ++k) d.p[k] = {t.corners[2 * k], t.corners[2 * k + 1]};
        dets.push_back(d);
      }
    }
    ++messages;
    // Only the bundle's ids; an id seen twice in one image is ambiguous, so it leaves that frame.
    std::map<int, int> count;
    for (const Detection& d : dets) ++count[d.id];
    std::vector<Detection> kept;
    for (const Detection& d : dets) {
      if (!wanted.count(d.id)) continue;
      if (count[d.id] > 1) {
        ++duplicate_ids;
        continue;
      }
      kept.push_back(d);
    }
    frames.push_back(std::move(kept));
  }
  bag.close();

  if (!have_camera) return fail("no valid sensor_msgs/CameraInfo on " + info_topic + " (K all zero?)");
  if (messages == 0)
    return fail("no messages on " + (det_topic.empty() ? image_topic : det_topic) +
                (bad_images ? " could be used (" + std::to_string(bad_images) + " images refused)" : ""));
  if (camera_changed) std::cerr << "calibrate_bundle: warning: the camera_info changes in the bag; using the first\n";
  if (duplicate_ids) std::cerr << "calibrate_bundle: " << duplicate_ids << " observations of an id seen twice in one image left out\n";

  BundleCalibrationOptions options;
  options.master_id = args.master;
  for (int id : args.ids) options.tag_sizes[id] = args.size;
  BundleCalibrationResult calibration;
  const Status st = calibrateBundle(frames, camera, options, &calibration);
  if (!st.ok()) return fail(st.message + " (" + std::to_string(messages) + " frames read)");

  std::fprintf(stderr, "calibrate_bundle: %zu of %zu frames used, %d observations (%d rejected), RMS %.3f px, master %d\n",
               calibration.frames_used.size(), messages, calibration.observations_used,
               calibration.observations_rejected, calibration.rms_residual_px, calibration.master_id);
  for (const BundleTag& t : calibration.tags)
    std::fprintf(stderr, "  tag %d: %d frames, RMS %.3f px, position sigma %.2f mm\n", t.id, t.observations, t.rms_px,
                 1e3 * std::sqrt(t.covariance[0] + t.covariance[7] + t.covariance[14]));
  std::set<int> missing = wanted;
  for (const BundleTag& t : calibration.tags) missing.erase(t.id);
  for (int id : missing)
    std::fprintf(stderr, "calibrate_bundle: warning: tag %d was never seen with another bundle tag: not in the layout\n", id);

  const std::string yaml = bundleLayoutYaml(args.bundle, calibration);
  if (args.out.empty()) {
    std::cout << yaml;
  } else {
    std::ofstream f(args.out);
    f << yaml;
    if (!f) return fail("cannot write " + args.out);
    std::cerr << "calibrate_bundle: wrote " << args.out << "\n";
  }
  return 0;
}
