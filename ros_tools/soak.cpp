// The soak run (soak.h).
#include "ros_tools/soak.h"

#include <dirent.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <unordered_map>

#include <boost/make_shared.hpp>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <nodelet/loader.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>

#include "ros_tools/flight_bench.h"
#include "common/ros_conversions.h"
#include "ravven_tag/TagDetectionArray.h"
#include "ravven_tag/fpga/emulated_device.h"

namespace ravven_tag {
namespace soak {

namespace {

constexpr double kSettleS = 0.25;

// Detections bit for bit: ids, family, hamming and corners (hex floats).
std::string signature(const TagDetectionArray& msg) {
  std::string s;
  char buf[64];
  for (const TagDetection& d : msg.detections) {
    for (int id : d.id) s += std::to_string(id) + ",";
    s += d.family + "," + std::to_string(d.hamming) + ":";
    for (double c : d.corners) {
      std::snprintf(buf, sizeof(buf), "%a ", c);
      s += buf;
    }
    s += ";";
  }
  return s;
}

struct Backend {
  std::string name, ns;
  std::vector<flight::NodeletSpec> nodelets;
  std::vector<std::string> loaded;
  ros::Publisher image_pub, info_pub;
  ros::Subscriber sub;
  std::mutex mutex;
  std::condition_variable cv;
  std::unordered_map<uint64_t, std::string> answers;  // stamp (ns) -> signature
  std::vector<std::string> first_loop;                // per bag frame
  std::vector<bool> have_first;
  long compared = 0, mismatched = 0, missed = 0;

  void onDetections(const TagDetectionArray::ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex);
    answers[msg->header.stamp.toNSec()] = signature(*msg);
    cv.notify_all();
  }
  // Waits for the answer to `stamp`; removes and returns it.
  bool take(const ros::Time& stamp, double timeout_s, std::string* sig) {
    std::unique_lock<std::mutex> lock(mutex);
    const uint64_t key = stamp.toNSec();
    const bool got = cv.wait_for(lock, std::chrono::duration<double>(timeout_s),
                                 [&] { return answers.count(key) > 0; });
    if (!got) return false;
    *sig = answers[key];
    answers.erase(key);
    return true;
  }
  void forget(const ros::Time& stamp) {
    std::lock_guard<std::mutex> lock(mutex);
    answers.erase(stamp.toNSec());
  }
};

std::string readStatusField(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string k = std::string(key) + ":";
  while (std::getline(in, line))
    if (line.compare(0, k.size(), k) == 0) return line.substr(k.size());
  return "";
}

// The value of `key` in the latest diagnostic status whose name starts with `prefix`.
class Diagnostics {
 public:
  explicit Diagnostics(ros::NodeHandle nh) {
    sub_ = nh.subscribe<diagnostic_msgs::DiagnosticArray>("/diagnostics", 100,
                                                          [this](const diagnostic_msgs::DiagnosticArray::ConstPtr& m) {
                                                            std::lock_guard<std::mutex> lock(mutex_);
                                                            for (const auto& s : m->status) latest_[s.name] = s;
                                                          });
  }
  // Names seen so far (for a report that found none).
  std::string names() {
    std::lock_guard<std::mutex> lock(mutex_);
    std::string out;
    for (const auto& kv : latest_) out += (out.empty() ? "" : ", ") + kv.first;
    return out;
  }
  // -1 when no status whose name contains `prefix` has `key`.
  long value(const std::string& prefix, const std::string& key) {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& kv : latest_) {
      if (kv.first.find(prefix) == std::string::npos) continue;
      for (const auto& v : kv.second.values)
        if (v.key == key) return std::atol(v.value.c_str());
    }
    return -1;
  }

 private:
  ros::Subscriber sub_;
  std::mutex mutex_;
  std::map<std::string, diagnostic_msgs::DiagnosticStatus> latest_;
};

sensor_msgs::ImagePtr badImage(int kind, const sensor_msgs::Image& good) {
  auto m = boost::make_shared<sensor_msgs::Image>(good);
  switch (kind % 4) {
    case 0: m->encoding = "16UC1"; break;                  // an encoding no stage takes
    case 1: m->width = m->height = 4; m->step = 4; m->data.resize(16); break;  // too small
    case 2: m->step = m->width - 1; break;                 // a row shorter than its pixels
    default: m->data.resize(m->data.size() / 2); break;    // data shorter than step x height
  }
  return m;
}

}  // namespace

ProcessSample sampleProcess(long frame) {
  ProcessSample s;
  s.frame = frame;
  s.rss_mb = std::atof(readStatusField("VmRSS").c_str()) / 1024.0;
  s.threads = std::atoi(readStatusField("Threads").c_str());
  if (DIR* d = ::opendir("/proc/self/fd")) {
    while (const dirent* e = ::readdir(d))
      if (e->d_name[0] != '.') ++s.fds;
    ::closedir(d);
    --s.fds;  // the directory itself
  }
  return s;
}

// The pinhole camera_info the soak publishes beside each image (no distortion).
sensor_msgs::CameraInfo cameraInfo(int width, int height, double fx, double fy, double cx, double cy) {
  sensor_msgs::CameraInfo info;
  info.width = width;
  info.height = height;
  info.header.frame_id = "camera";
  info.distortion_model = "plumb_bob";
  info.D.assign(5, 0.0);
  info.K = {fx, 0, cx, 0, fy, cy, 0, 0, 1};
  info.P = {fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0};
  return info;
}

// Connected: every image topic has its subscriber, every output its publisher; false after
// timeout_s without.
bool waitConnected(const std::vector<std::unique_ptr<Backend>>& backends, double timeout_s) {
  const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(timeout_s);
  for (;;) {
    bool all = true;
    for (auto& b : backends)
      all = all && b->sub.getNumPublishers() > 0 && (b->name == "fpga" || b->image_pub.getNumSubscribers() > 0);
    if (all) return true;
    if (ros::WallTime::now() > deadline) return false;
    ros::WallDuration(0.05).sleep();
  }
}

// Sets up and loads backend `name` (for "fpga", also the emulated device at device_path); false
// with the reason in `failure`.
bool addBackend(const std::string& name, const SoakOptions& opt, ros::NodeHandle& nh, nodelet::Loader& loader,
                const std::string& device_path, int width, int height, int n,
                std::unique_ptr<fpga::EmulatedDevice>* device, std::vector<std::unique_ptr<Backend>>* backends,
                std::string* failure) {
  auto b = std::make_unique<Backend>();
  b->name = name;
  b->ns = "/soak/" + name;
  b->nodelets = flight::backendNodelets(name);
  if (b->nodelets.empty()) {
    *failure = "unknown backend " + name;
    return false;
  }
  const std::string det = b->ns + "/" + b->nodelets.back().name;
  nh.setParam(det + "/families", opt.families);
  nh.setParam(det + "/tag_size", opt.tag_size);
  nh.setParam(det + "/publish_tf", false);
  for (const flight::NodeletSpec& s : b->nodelets) {
    nh.setParam(b->ns + "/" + s.name + "/threads", opt.threads);
    nh.setParam(b->ns + "/" + s.name + "/inline_input", s.inline_input);
    nh.setParam(b->ns + "/" + s.name + "/queue_size", 20);
  }
  if (name == "fpga") {
    fpga::EmulatedDeviceOptions dopt;
    dopt.initial.binarize.statistics_mode = StatisticsMode::kCurrentFrame;  // each frame on its own
    const Status st = fpga::EmulatedDevice::create(device_path, width, height, 4, device, dopt);
    if (!st.ok()) {
      *failure = "emulated device: " + st.message;
      return false;
    }
    const std::string fe = b->ns + "/" + b->nodelets.front().name;
    nh.setParam(fe + "/source", std::string("file"));
    nh.setParam(fe + "/device", device_path);
    nh.setParam(fe + "/statistics_mode", 1);
  }
  b->image_pub = nh.advertise<sensor_msgs::Image>(b->ns + "/image", 20);
  b->info_pub = nh.advertise<sensor_msgs::CameraInfo>(b->ns + "/camera_info", 20);
  Backend* raw = b.get();
  b->sub = nh.subscribe<TagDetectionArray>(b->ns + "/tag_detections", 100,
                                           [raw](const TagDetectionArray::ConstPtr& m) { raw->onDetections(m); });
  for (const flight::NodeletSpec& s : b->nodelets) {
    const std::string full = b->ns + "/" + s.name;
    if (!loader.load(full, s.type, nodelet::M_string(), nodelet::V_string())) {
      *failure = "cannot load " + std::string(s.type);
      return false;
    }
    b->loaded.push_back(full);
  }
  b->first_loop.assign(n, "");
  b->have_first.assign(n, false);
  backends->push_back(std::move(b));
  return true;
}

// The report's totals and checks after the run: answers, the nodelets' diagnostics against the
// faults injected, and the growth of memory, descriptors and threads.
void finishReport(const SoakOptions& opt, Diagnostics& diagnostics,
                  const std::vector<std::unique_ptr<Backend>>& backends, SoakReport* rep) {
  rep->samples.push_back(sampleProcess(rep->frames));
  for (auto& b : backends) {
    rep->compared += b->compared;
    rep->mismatched += b->mismatched;
    rep->missed += b->missed;
    if (b->mismatched > 0)
      rep->failures.push_back(b->name + ": " + std::to_string(b->mismatched) + " frames differ from the first loop's");
    if (b->missed > 0) rep->failures.push_back(b->name + ": " + std::to_string(b->missed) + " frames not answered");
    // Status names are "<nodelet name>: <task>", the name with or without its leading slash.
    const std::string at = b->ns.substr(1) + "/";
    if (b->name == "fused") rep->dropped_fused = diagnostics.value(at + "detector", "frames dropped");
    if (b->name == "chain") rep->dropped_chain = diagnostics.value(at + "preprocess", "frames dropped");
    if (b->name == "fpga") rep->corrupt_fpga = diagnostics.value(at + "fpga_frontend", "corrupt frames");
  }
  if (rep->dropped_fused < 0 && rep->dropped_chain < 0 && rep->corrupt_fpga < 0)
    rep->failures.push_back("no diagnostics of the nodelets (seen: " + diagnostics.names() + ")");
  for (auto& b : backends) {
    if (b->name == "fused" && rep->dropped_fused != rep->bad_messages)
      rep->failures.push_back("fused: " + std::to_string(rep->dropped_fused) + " frames dropped for " +
                             std::to_string(rep->bad_messages) + " bad messages");
    if (b->name == "chain" && rep->dropped_chain != rep->bad_messages)
      rep->failures.push_back("chain: " + std::to_string(rep->dropped_chain) + " frames dropped for " +
                             std::to_string(rep->bad_messages) + " bad messages");
    if (b->name == "fpga" && rep->corrupt_fpga != rep->list_faults)
      rep->failures.push_back("fpga: " + std::to_string(rep->corrupt_fpga) + " corrupt frames for " +
                             std::to_string(rep->list_faults) + " damaged lists");
  }
  // Growth from the first report on (the start is before the first frames' allocations).
  if (rep->samples.size() >= 3) {
    const ProcessSample& base = rep->samples[1];
    for (std::size_t i = 2; i < rep->samples.size(); ++i) {
      const ProcessSample& s = rep->samples[i];
      if (s.rss_mb - base.rss_mb > opt.max_rss_growth_mb) {
        char buf[160];
        std::snprintf(buf, sizeof(buf), "memory grew %.1f MB from frame %ld to frame %ld", s.rss_mb - base.rss_mb,
                      base.frame, s.frame);
        rep->failures.push_back(buf);
        break;
      }
    }
    const ProcessSample& last = rep->samples.back();
    if (last.fds > base.fds)
      rep->failures.push_back("open descriptors grew from " + std::to_string(base.fds) + " to " + std::to_string(last.fds));
    if (last.threads > base.threads)
      rep->failures.push_back("threads grew from " + std::to_string(base.threads) + " to " + std::to_string(last.threads));
  } else {
    rep->failures.push_back("fewer than two reports: raise frames or lower report_every");
  }
}

SoakReport runSoak(const SoakOptions& opt, const std::vector<sensor_msgs::ImageConstPtr>& frames, double fx,
                   double fy, double cx, double cy) {
  SoakReport rep;
  if (frames.empty()) {
    rep.failures.push_back("no frames");
    return rep;
  }
  ros::NodeHandle nh;
  ros::AsyncSpinner spinner(2);
  spinner.start();
  Diagnostics diagnostics(nh);
  nodelet::Loader loader(false);
  const int n = static_cast<int>(frames.size());
  const int width = static_cast<int>(frames[0]->width), height = static_cast<int>(frames[0]->height);

  std::unique_ptr<fpga::EmulatedDevice> device;
  const std::string device_path = "/tmp/ravven_soak_fpga_" + std::to_string(::getpid());
  std::vector<std::unique_ptr<Backend>> backends;
  for (const std::string& name : opt.backends) {
    std::string failure;
    if (!addBackend(name, opt, nh, loader, device_path, width, height, n, &device, &backends, &failure)) {
      rep.failures.push_back(failure);
      return rep;
    }
  }
  struct Cleanup {
    nodelet::Loader* loader;
    std::vector<std::unique_ptr<Backend>>* backends;
    std::string path;
    ~Cleanup() {
      for (auto& b : *backends)
        for (const std::string& l : b->loaded) loader->unload(l);
      std::remove(path.c_str());
    }
  } cleanup{&loader, &backends, device_path};
  if (!waitConnected(backends, 30.0)) {
    rep.failures.push_back("the nodelets did not connect within 30 s");
    return rep;
  }

  const sensor_msgs::CameraInfo info = cameraInfo(width, height, fx, fy, cx, cy);
  ros::Time stamp = ros::Time::now();
  auto nextStamp = [&stamp] {
    stamp += ros::Duration(0.001);
    return stamp;
  };
  auto publishTo = [&](Backend& b, const sensor_msgs::ImageConstPtr& img, const ros::Time& t) {
    auto i = boost::make_shared<sensor_msgs::CameraInfo>(info);
    i->header.stamp = t;
    b.info_pub.publish(i);
    if (img) b.image_pub.publish(img);
  };

  rep.samples.push_back(sampleProcess(0));
  std::fprintf(stderr, "[soak] %ld frames (%d looped, %dx%d), backends", opt.frames, n, width, height);
  for (auto& b : backends) std::fprintf(stderr, " %s", b->name.c_str());
  std::fprintf(stderr, "; a fault every %d frames\n", opt.fault_every);

  // The fpga backend answers frame k when frame k+1 has been written: pending is frame k, and
  // `faulted` says that no answer will come for it. After a frame with nothing to wait for, the
  // loop gives FpgaFrontend kSettleS to take that frame off the ring before it writes the next
  // one (else FpgaFrontend may see only the newer frame, skip one and lose a pair).
  struct Pending {
    bool valid = false, faulted = false;
    long k = 0;
    ros::Time stamp;
  } fpga_pending;
  int fault_kind = 0;
  bool swallow_next = false;
  auto checkAnswer = [&](Backend& b, long k, const ros::Time& t, bool faulted) {
    std::string sig;
    if (faulted) {  // no answer is expected (nor waited for: the device would stall meanwhile)
      b.forget(t);
      return;
    }
    const bool got = b.take(t, opt.answer_timeout_s, &sig);
    if (!got) {
      ++b.missed;
      if (b.missed <= 5) std::fprintf(stderr, "[soak] %s: no answer to frame %ld\n", b.name.c_str(), k);
      return;
    }
    const int i = static_cast<int>(k % n);
    if (!b.have_first[i]) {
      b.first_loop[i] = sig;
      b.have_first[i] = true;
      return;
    }
    ++b.compared;
    if (sig != b.first_loop[i]) {
      ++b.mismatched;
      if (b.mismatched <= 5) std::fprintf(stderr, "[soak] %s: frame %ld differs from the first loop's\n", b.name.c_str(), k);
    }
  };

  for (long k = 0; k < opt.frames && ros::ok(); ++k) {
    const sensor_msgs::ImageConstPtr& img = frames[static_cast<std::size_t>(k % n)];
    // A fault between frames k-1 and k.
    bool fpga_faulted = false;
    if (opt.fault_every > 0 && k > 0 && k % opt.fault_every == 0) {
      switch (fault_kind++ % 4) {
        case 0:
        case 2: {  // a bad message to the image-fed backends
          const sensor_msgs::ImagePtr bad = badImage(fault_kind / 2, *img);
          bad->header.stamp = nextStamp();
          for (auto& b : backends)
            if (b->name != "fpga") publishTo(*b, bad, bad->header.stamp);
          ++rep.bad_messages;
          break;
        }
        case 1:  // a damaged segment list (frame k's, carrying k-1's list): bits flipped, or cut short
          if (device) {
            if ((fault_kind / 4) % 2 == 0) {
              device->flipBitsInNextList(3, static_cast<uint64_t>(k), fpga::BitFlipTarget::kListPayload);
            } else {
              device->truncateNextList(30);
            }
            ++rep.list_faults;
            fpga_faulted = true;
          }
          break;
        default:  // the device swallows frame k
          if (device) {
            swallow_next = true;
            ++rep.stalls;
            fpga_faulted = true;
          }
          break;
      }
    }
    const ros::Time t = nextStamp();
    for (auto& b : backends) {
      if (b->name == "fpga") {
        auto i = boost::make_shared<sensor_msgs::CameraInfo>(info);
        i->header.stamp = t;
        b->info_pub.publish(i);
        PixelFormat format;
        ImageView<const uint8_t> in;
        if (imageView(*img, &format, &in).ok()) {
          device->setStalled(swallow_next);
          fpga::EmulatedFrameReport r;
          device->writeFrame(in, format, &r, t.toNSec());
          device->setStalled(false);
        }
      } else {
        auto copy = boost::make_shared<sensor_msgs::Image>(*img);
        copy->header.stamp = t;
        publishTo(*b, copy, t);
      }
    }
    const bool swallowed = swallow_next;
    swallow_next = false;
    ++rep.frames;
    for (auto& b : backends) {
      if (b->name != "fpga") {
        checkAnswer(*b, k, t, false);
        continue;
      }
      // A swallowed frame k: nothing was written, so the pending frame k-1 is still waiting for
      // its list, which frame k+1 carries (the device's list is still k-1's); k gets no answer.
      if (swallowed) continue;
      // Frame k carries frame k-1's list: a damaged list loses k-1 and, unpaired, k too.
      // k's pairing; the frame after a damaged one is unpaired too.
      if (fpga_pending.valid) {
        const bool none = fpga_pending.faulted || fpga_faulted;
        checkAnswer(*b, fpga_pending.k, fpga_pending.stamp, none);
        if (none) ros::WallDuration(kSettleS).sleep();
      }
      fpga_pending.valid = true;
      fpga_pending.k = k;
      fpga_pending.stamp = t;
      fpga_pending.faulted = fpga_faulted;
    }
    if (opt.report_every > 0 && (k + 1) % opt.report_every == 0) {
      rep.samples.push_back(sampleProcess(k + 1));
      const ProcessSample& s = rep.samples.back();
      std::fprintf(stderr, "[soak] frame %ld: rss %.1f MB, %d fds, %d threads\n", s.frame, s.rss_mb, s.fds, s.threads);
    }
  }
  // The last fpga frame's list: one more frame carries it (not counted).
  if (device && fpga_pending.valid) {
    PixelFormat format;
    ImageView<const uint8_t> in;
    if (imageView(*frames[0], &format, &in).ok()) device->writeFrame(in, format, nullptr, nextStamp().toNSec());
    for (auto& b : backends)
      if (b->name == "fpga") checkAnswer(*b, fpga_pending.k, fpga_pending.stamp, fpga_pending.faulted);
  }
  // Diagnostics are published about once a second.
  ros::WallDuration(2.5).sleep();
  finishReport(opt, diagnostics, backends, &rep);
  spinner.stop();
  return rep;
}

std::string formatReport(const SoakReport& r) {
  std::ostringstream o;
  char buf[200];
  for (const ProcessSample& s : r.samples) {
    std::snprintf(buf, sizeof(buf), "frame %8ld  rss %7.1f MB  fds %4d  threads %4d\n", s.frame, s.rss_mb, s.fds, s.threads);
    o << buf;
  }
  o << "frames " << r.frames << ", compared with the first loop " << r.compared << ", differing " << r.mismatched
    << ", not answered " << r.missed << "\n";
  o << "faults: " << r.bad_messages << " bad messages (dropped: fused " << r.dropped_fused << ", chain "
    << r.dropped_chain << "), " << r.list_faults << " damaged lists (fpga corrupt frames " << r.corrupt_fpga << "), "
    << r.stalls << " swallowed frames\n";
  for (const std::string& f : r.failures) o << "FAILED: " << f << "\n";
  o << (r.ok() ? "soak: passed\n" : "soak: FAILED\n");
  return o.str();
}

}  // namespace soak
}  // namespace ravven_tag
