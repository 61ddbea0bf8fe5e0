// bag_bench: plays a flight bag through the REAL nodelets (docs/design.md "Measuring": rosbags through
// the real chain; thesis 5.5, Tables 5.19-5.22 for the per-stage table) and reports, per backend:
// end-to-end latency image stamp -> tag_detections and -> tf, frames dropped, CPU use, the
// per-stage times, the highest playback rate with < 5% of frames dropped, detections, and the
// pose error against the bag's ground truth; ratios against AprilTag 3 in the same run.
//
// One process: a nodelet::Loader loads each backend's nodelets as pipeline.launch does (same
// nodelet names, parameters and relative topics, in the namespace /bag_bench/<backend>), and
// this program publishes the bag's frames into it restamped with ros::Time::now(), so messages
// travel as shared pointers exactly as inside a nodelet manager.
//
// The fpga backend: FpgaFrontend + QuadDecodePose as launch/include/fpga_backend.launch
// loads them, reading an emulated device file that this program writes with the bit-exact model
// (fpga::EmulatedDevice, as fpga_emulator does) in place of publishing the image. On the Zynq that
// model's work is the FPGA's, so it runs on the publishing thread, whose CPU is excluded from the
// pipeline's and reported on its own ("device ms/f"); the pipeline's CPU is then what the ARM
// would spend: reading + decoding the buffers (FpgaFrontend's device thread) and the back end.
// The list of frame N rides in frame N+1, so its detections come one frame period later.
//
// --monitor NS instead attaches to a pipeline started elsewhere (pipeline.launch fed by
// `rosbag play`, as demo_flight.sh does): it publishes nothing, prints each frame's detections
// and the camera track they imply, and measures latency from the image's arrival here.
#include <sched.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <nodelet/loader.h>
#include <ros/ros.h>

#include "ros_tools/flight_bag.h"
#include "ros_tools/flight_bench.h"
#include "ros_tools/flight_plot.h"
#include "common/ros_conversions.h"
#include "ravven_tag/cpu_hold.h"
#include "ravven_tag/fpga/emulated_device.h"

using namespace ravven_tag;
using namespace ravven_tag::flight;

namespace {

constexpr double kMaxDropFraction = 0.05;  // the "sustained rate" criterion
constexpr double kMaxRateFactor = 64.0;    // the search stops doubling here
constexpr double kMinFeedFraction = 0.95;  // a search pass counts only if the feed played this much of its rate
constexpr int kBisections = 4;
constexpr double kNearM = 3.0;             // pose error statistics over tags nearer than this
constexpr int kFpgaBuffers = 4;            // the emulated device's ring (fpga_emulator's default)
constexpr double kProbeMs = 4.0;           // the host-jitter probe's loop (about the detector's median frame here)
constexpr double kStallPeriodMs = 2.0;     // the host-stall monitor's wake-ups (--realtime)
constexpr double kStallMs = 1.0;           // a wake-up later than this is a stall
constexpr double kLongStallMs = 5.0;       // the latency target of a frame: a stall this long spoils one alone

// A fixed CPU loop timed at the camera rate, the machine's own jitter (--probe-frames).
struct HostProbe {
  int frames = 0;
  double min_ms = 0, p50_ms = 0, p99_ms = 0, max_ms = 0;
};

struct Options {
  std::string bag, out = "bag_bench_out", monitor_ns;
  std::vector<std::string> backends = {"chain", "fused", "apriltag3", "fpga"};
  double rate = 1.0;
  int frames = 0;            // 0 = all
  int search_frames = 240;
  int search_start = 180;    // frame the search passes start at (3 s in: past the first hover)
  bool search = true;
  int workers = 4;            // the manager's callback threads (pipeline.launch num_worker_threads)
  int threads = 2;            // ~threads of every ravven nodelet (pipeline.launch threads, default 2)
  int queue_size = 5;
  bool inline_chain = true;   // ~inline_input of the chain's stages 2..5 (pipeline.launch inline_chain)
  int rounds = 1;             // the backends run this many times, in turn (--rounds)
  int probe_frames = 300;       // --probe-frames N: the host-jitter probe's runs (0: none)
  bool stall_monitor = true;    // --no-stall-monitor: no HostStallMonitor during the main passes
  HostProbe probe;              // its result
  bool inline_camera = false;   // --inline-camera: ~inline_camera (pipeline.launch inline_camera:=true)
  bool hold_cpus = false;       // --hold-cpus: a CpuHold over the whole run (pipeline.launch hold_cpus:=true)
  std::string hold_text;        // what the hold held, for the report ("" when not asked)
  bool queued_monitor = false;  // --queued-monitor: outputs reach the monitor through a spinner thread
  int realtime = 0;           // SCHED_FIFO priority of every thread of this program (--realtime; 0: normal)
  std::string realtime_error; // why --realtime could not be applied ("" when it was, or not asked)
  int stage_frames = -1;      // frames of the pass for the per-stage table (--stage-frames; -1: as the main pass, 0: none)
  double tag_size = 0.16;
  std::string families = "tag36h11";
  std::string camera_frame = "camera";
};

struct PassResult {
  double rate_x = 0.0;
  int published = 0, detected = 0, dropped = 0, detections = 0, frames_with_tags = 0;
  std::vector<double> det_latency_ms, tf_latency_ms;
  double cpu_s = 0.0, wall_s = 0.0;
  double device_cpu_s = 0.0;  // fpga: the emulated device's model (excluded from cpu_s)
  double feed_rate_x = 0.0;   // the playback factor the feed achieved (fpga: the model in the loop)
  std::map<std::string, std::vector<double>> stage_ms;
  std::vector<FrameOutput> outputs;
  // The host-stall monitor during this pass (main passes under --realtime): stalls over kStallMs
  // and kLongStallMs, the longest, the frames whose latency interval met one, and the latencies
  // of the other frames.
  bool stalls_measured = false;
  int stalls = 0, long_stalls = 0, frames_hit = 0;
  double longest_stall_ms = 0.0;
  std::vector<double> det_latency_unhit_ms;
  double dropFraction() const { return published > 0 ? static_cast<double>(dropped) / published : 1.0; }
};

struct PoseStats {
  std::vector<double> pos_cm, rot_deg;          // tags nearer than kNearM
  std::vector<double> pos_cm_all;               // every tag
  std::vector<double> tf_pos_cm, tf_rot_deg;    // the published tf (nearer than kNearM)
};

struct BackendResult {
  std::string backend;
  bool ok = false;
  std::string error;
  PassResult main;
  double max_rate_x = 0.0;
  bool max_rate_capped = false;
  PoseStats pose;
};

// --hold-cpus: held from before the probe to the end of the run (cpu_hold.h).
CpuHold g_cpu_hold;

// CPU seconds of the whole process (a thread's own: flight::threadCpuSeconds).
double processCpuSeconds() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_utime.tv_sec + ru.ru_stime.tv_sec + 1e-6 * (ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

void summarize(const std::vector<FrameOutput>& outputs, PassResult* r) {
  r->outputs = outputs;
  for (const FrameOutput& o : outputs) {
    if (!o.published) continue;
    ++r->published;
    if (!o.detected) {
      ++r->dropped;
      continue;
    }
    ++r->detected;
    r->det_latency_ms.push_back(1e3 * o.detection_latency_s);
    const int n = o.detections ? static_cast<int>(o.detections->detections.size()) : 0;
    r->detections += n;
    if (n > 0) ++r->frames_with_tags;
    if (o.tf_seen) r->tf_latency_ms.push_back(1e3 * o.tf_latency_s);
  }
}

// The host-stall monitor's findings over a pass (summarized already) into r; its threads' CPU
// is taken out of the pass's (the monitor is not the pipeline).
void addStalls(const std::vector<HostStallMonitor::Stall>& stalls, double monitor_cpu_s, PassResult* r) {
  r->cpu_s = std::max(0.0, r->cpu_s - monitor_cpu_s);
  r->stalls_measured = true;
  for (const HostStallMonitor::Stall& st : stalls) {
    ++r->stalls;
    if (st.ms() > kLongStallMs) ++r->long_stalls;
    r->longest_stall_ms = std::max(r->longest_stall_ms, st.ms());
  }
  const std::vector<bool> hit = framesHitByStalls(r->outputs, stalls);
  for (std::size_t k = 0; k < r->outputs.size(); ++k) {
    const FrameOutput& o = r->outputs[k];
    if (!o.published || !o.detected) continue;
    if (hit[k]) {
      ++r->frames_hit;
    } else {
      r->det_latency_unhit_ms.push_back(1e3 * o.detection_latency_s);
    }
  }
}

// What feeds a backend: the image topic, or (fpga) the emulated device written with the model.
struct Feed {
  FramePublisher* pub = nullptr;
  fpga::EmulatedDevice* device = nullptr;  // fpga: frames go here; only camera_info is published
  // Frames by which the detections lag the input (fpga: 1, the list rides in the next frame).
  int lag() const { return device ? 1 : 0; }
  // Feeds frame f stamped `stamp`; adds the device model's CPU time (this thread) to *device_cpu_s.
  void feed(const FlightBag& bag, int f, const ros::Time& stamp, double* device_cpu_s) {
    if (!device) {
      pub->publish(bag, f, stamp);
      return;
    }
    pub->publishInfo(bag, f, stamp);
    if (f < 0 || f >= static_cast<int>(bag.images.size()) || !bag.images[f]) return;
    PixelFormat format;
    ImageView<const uint8_t> in;
    if (!imageView(*bag.images[f], &format, &in).ok()) return;
    const double c0 = threadCpuSeconds();
    fpga::EmulatedFrameReport rep;
    const Status st = device->writeFrame(in, format, &rep, stamp.toNSec());
    *device_cpu_s += threadCpuSeconds() - c0;
    if (!st.ok()) std::fprintf(stderr, "[bag_bench] emulated device: %s\n", st.message.c_str());
  }
};

// Publishes frames [first, first + count) at rate_x times the bag's rate (lockstep: each frame
// only after the previous one's detections arrived), then waits for the stragglers. With a lag
// (fpga), lockstep waits for the frame `lag` before, and `lag` more frames (the last one again,
// with stamps nobody expects) carry the last lists out.
PassResult runPass(const FlightBag& bag, Feed* feed, OutputMonitor* mon, int first, int count,
                   double rate_x, bool lockstep) {
  PassResult r;
  r.rate_x = rate_x;
  mon->reset(static_cast<int>(bag.images.size()));
  const double period = 1.0 / (bag.rate_hz * rate_x);
  const double cpu0 = processCpuSeconds(), pub_cpu0 = threadCpuSeconds();
  const double in_publish0 = feed->pub->publishCpuSeconds();
  const double hold0 = g_cpu_hold.cpuSeconds();
  const ros::WallTime start = ros::WallTime::now();
  for (int k = 0; k < count && ros::ok(); ++k) {
    const int f = first + k;
    if (!lockstep) {
      const ros::WallTime due = start + ros::WallDuration(k * period);
      const ros::WallDuration wait = due - ros::WallTime::now();
      if (wait > ros::WallDuration(0)) wait.sleep();
    }
    const ros::Time stamp = ros::Time::now();
    mon->expect(f, stamp);
    feed->feed(bag, f, stamp, &r.device_cpu_s);
    if (lockstep && k >= feed->lag()) mon->waitFor(f - feed->lag(), 2.0);
  }
  if (count > 1) {
    // Frames 0 .. count-1 were due over (count - 1) periods; the feed took this long for them.
    const double fed_s = (ros::WallTime::now() - start).toSec();
    r.feed_rate_x = fed_s > 0 ? rate_x * std::min(1.0, (count - 1) * period / fed_s) : rate_x;
  } else {
    r.feed_rate_x = rate_x;
  }
  for (int k = 0; k < feed->lag() && count > 0 && ros::ok(); ++k) {
    if (!lockstep) {
      const ros::WallTime due = start + ros::WallDuration((count + k) * period);
      const ros::WallDuration wait = due - ros::WallTime::now();
      if (wait > ros::WallDuration(0)) wait.sleep();
    }
    feed->feed(bag, first + count - 1, ros::Time::now(), &r.device_cpu_s);
  }
  mon->drain(1.0, 10.0);
  const ros::WallTime end = std::max(mon->lastArrival(), start);
  // The publishing thread's own CPU (copying frames out of the bag) is not the pipeline's.
  // What runs inside its publish calls is the pipeline's (all of it with --inline-camera).
  // Nor is the CPU hold's spinning (--hold-cpus): it is the CPUs' idle time.
  r.cpu_s = (processCpuSeconds() - cpu0) - (threadCpuSeconds() - pub_cpu0) +
            (feed->pub->publishCpuSeconds() - in_publish0) - (g_cpu_hold.cpuSeconds() - hold0);
  r.wall_s = std::max(1e-6, (end - start).toSec());
  r.stage_ms = mon->stageMs();
  summarize(mon->outputs(), &r);
  return r;
}

void poseStats(const FlightBag& bag, const PassResult& r, PoseStats* s) {
  for (size_t f = 0; f < r.outputs.size(); ++f) {
    const FrameOutput& o = r.outputs[f];
    if (!o.detected || !o.detections) continue;
    for (const TagDetection& d : o.detections->detections) {
      PoseError e;
      if (!poseError(bag, static_cast<int>(f), d, &e)) continue;
      s->pos_cm_all.push_back(100.0 * e.position_m);
      if (e.distance_m < kNearM) {
        s->pos_cm.push_back(100.0 * e.position_m);
        s->rot_deg.push_back(e.rotation_deg);
      }
    }
    for (const auto& kv : o.tf_camera_from_tag) {
      PoseError e;
      if (poseError(bag, static_cast<int>(f), kv.first, kv.second, &e) && e.distance_m < kNearM) {
        s->tf_pos_cm.push_back(100.0 * e.position_m);
        s->tf_rot_deg.push_back(e.rotation_deg);
      }
    }
  }
}

bool waitForConnections(const Feed& feed, OutputMonitor* mon, double timeout_s) {
  const ros::WallTime start = ros::WallTime::now();
  while (ros::ok() && (ros::WallTime::now() - start).toSec() < timeout_s) {
    if ((feed.device || feed.pub->imageSubscribers() > 0) && mon->detectionPublishers() > 0) return true;
    ros::WallDuration(0.05).sleep();
  }
  return false;
}

BackendResult benchBackend(const Options& opt, const FlightBag& bag, nodelet::Loader* loader,
                           const std::string& backend) {
  BackendResult res;
  res.backend = backend;
  const std::string ns = "/bag_bench/" + backend;
  const std::vector<NodeletSpec> nodelets = backendNodelets(backend);
  ros::NodeHandle nh;
  // Parameters as pipeline.launch + tags_flight.yaml set them.
  const std::string det = ns + "/" + nodelets.back().name;
  nh.setParam(det + "/families", opt.families);
  nh.setParam(det + "/tag_size", opt.tag_size);
  nh.setParam(det + "/publish_tf", true);
  nh.setParam(det + "/tag_frame_prefix", std::string("tag_"));
  for (const NodeletSpec& n : nodelets) {
    nh.setParam(ns + "/" + n.name + "/queue_size", opt.queue_size);
    nh.setParam(ns + "/" + n.name + "/threads", opt.threads);
    nh.setParam(ns + "/" + n.name + "/inline_input", n.inline_input && opt.inline_chain);
    // fpga: the frames come from the device file, not the image topic.
    nh.setParam(ns + "/" + n.name + "/inline_camera", opt.inline_camera && backend != "fpga");
  }
  if (backend == "apriltag3") nh.setParam(det + "/nthreads", opt.threads);

  const int frames = static_cast<int>(bag.images.size());
  FramePublisher pub(nh, ns + "/image", ns + "/camera_info");
  OutputMonitor mon(nh, ns, opt.camera_frame, "tag_", frames, !opt.queued_monitor);
  Feed feed;
  feed.pub = &pub;
  std::unique_ptr<fpga::EmulatedDevice> device;
  std::string device_path;
  if (backend == "fpga") {
    // The device file exists before FpgaFrontend opens it; frames are the bag's size.
    ImageView<const uint8_t> first_view;
    PixelFormat format;
    for (const auto& img : bag.images) {
      if (img && imageView(*img, &format, &first_view).ok()) break;
    }
    device_path = "/tmp/bag_bench_fpga_" + std::to_string(::getpid());
    const Status st = fpga::EmulatedDevice::create(device_path, first_view.width, first_view.height,
                                                   kFpgaBuffers, &device);
    if (!st.ok()) {
      res.error = "emulated device: " + st.message;
      return res;
    }
    feed.device = device.get();
    const std::string fe = ns + "/" + nodelets.front().name;
    nh.setParam(fe + "/source", std::string("file"));
    nh.setParam(fe + "/device", device_path);
    nh.setParam(fe + "/frame_id", opt.camera_frame);
    // The gaps between passes (drain, search) are not stalls of a streaming camera.
    nh.setParam(fe + "/stall_timeout", 30.0);
    // Like for like with the chain, whose KirschBinarize thresholds each frame with its own
    // statistics (the CPU default): the device is configured the same way, so that the
    // detections can be compared frame by frame (the hardware's previous-frame mode differs on
    // every frame after a change of light).
    nh.setParam(fe + "/statistics_mode", 1);
  }
  struct RemoveFile {
    std::string path;
    ~RemoveFile() {
      if (!path.empty()) std::remove(path.c_str());
    }
  } remove_device{device_path};
  std::vector<std::string> loaded;
  for (const NodeletSpec& n : nodelets) {
    const std::string name = ns + "/" + n.name;
    if (!loader->load(name, n.type, nodelet::M_string(), nodelet::V_string())) {
      res.error = "cannot load " + std::string(n.type) + " (is the package built and sourced?)";
      for (const std::string& l : loaded) loader->unload(l);
      return res;
    }
    loaded.push_back(name);
  }
  if (!waitForConnections(feed, &mon, 10.0)) {
    res.error = "the nodelets did not connect within 10 s";
    for (const std::string& l : loaded) loader->unload(l);
    return res;
  }
  // Warm-up (first-frame allocations, connection set-up of the chain's inner topics).
  runPass(bag, &feed, &mon, 0, std::min(frames, 10), 1.0, true);

  const int count = opt.frames > 0 ? std::min(opt.frames, frames) : frames;
  std::fprintf(stderr, "[bag_bench] %s: %d frames at %.2gx (%.0f Hz)\n", backend.c_str(), count,
               opt.rate, bag.rate_hz * opt.rate);
  // The main pass measures what a deployment costs: tag_detections and tf listened to, the
  // stages' lazy stage_timings not (the chain would otherwise pay five messages a frame to this
  // program, the fused nodelet one: about a tenth of the chain's CPU, measured). The
  // per-stage table comes from a pass of its own that listens to them too.
  mon.listenToStageTimings(false);
  // Under SCHED_FIFO, the host-stall monitor one priority above the pipeline runs beside the main
  // pass, so that its latency tail can be told apart from the machine's own (HostStallMonitor).
  HostStallMonitor stall_monitor;
  std::string stall_error;
  const bool stalls_on = opt.stall_monitor && opt.realtime > 0 && opt.realtime < 99 && opt.realtime_error.empty() &&
                         stall_monitor.start(opt.realtime + 1, kStallPeriodMs, kStallMs, &stall_error);
  if (!stall_error.empty()) std::fprintf(stderr, "[bag_bench] no host-stall monitor: %s\n", stall_error.c_str());
  res.main = runPass(bag, &feed, &mon, 0, count, opt.rate, false);
  if (stalls_on) {
    const std::vector<HostStallMonitor::Stall> stalls = stall_monitor.stop();
    addStalls(stalls, stall_monitor.cpuSeconds(), &res.main);
  }
  poseStats(bag, res.main, &res.pose);
  if (opt.stage_frames != 0) {
    mon.listenToStageTimings(true);
    const int n = opt.stage_frames < 0 ? count : std::min(opt.stage_frames, frames);
    std::fprintf(stderr, "[bag_bench] %s: %d frames again, for the per-stage table\n", backend.c_str(), n);
    res.main.stage_ms = runPass(bag, &feed, &mon, 0, n, opt.rate, false).stage_ms;
    mon.listenToStageTimings(false);
  }

  if (opt.search) {
    const int first = std::min(opt.search_start, std::max(0, frames - opt.search_frames));
    const int n = std::min(opt.search_frames, frames - first);
    auto passes = [&](double x) {
      const PassResult p = runPass(bag, &feed, &mon, first, n, x, false);
      // A rate the feed could not play is not reached, whatever the drops: the fpga feed runs
      // the device model in this program's publishing thread, so it may fall behind the clock
      // (then no frame is dropped because frames come slower than asked).
      const bool kept_up = p.feed_rate_x >= kMinFeedFraction * x;
      char behind[64] = "";
      if (!kept_up) std::snprintf(behind, sizeof(behind), ", the feed reached only %.2fx", p.feed_rate_x);
      std::fprintf(stderr, "[bag_bench] %s: %6.2fx (%6.0f Hz): %3d/%d dropped (%.1f%%)%s\n", backend.c_str(), x,
                   x * bag.rate_hz, p.dropped, p.published, 100.0 * p.dropFraction(), behind);
      return p.dropFraction() < kMaxDropFraction && kept_up;
    };
    double lo = 0.0, hi = 0.0;
    // Doubling from 1x (or halving when 1x already drops), then bisection.
    if (passes(1.0)) {
      lo = 1.0;
      for (double x = 2.0; x <= kMaxRateFactor; x *= 2.0) {
        if (!passes(x)) {
          hi = x;
          break;
        }
        lo = x;
      }
      if (hi == 0.0) res.max_rate_capped = true;
    } else {
      hi = 1.0;
      for (double x = 0.5; x >= 1.0 / 16; x /= 2.0) {
        if (passes(x)) {
          lo = x;
          break;
        }
        hi = x;
      }
    }
    if (lo > 0.0 && hi > 0.0) {
      for (int i = 0; i < kBisections; ++i) {
        const double mid = 0.5 * (lo + hi);
        if (passes(mid)) {
          lo = mid;
        } else {
          hi = mid;
        }
      }
    }
    res.max_rate_x = lo;
  }
  for (const std::string& l : loaded) loader->unload(l);
  res.ok = true;
  return res;
}

// ---- report ---------------------------------------------------------------------------------

// A JSON array; a value that is not finite (a failed run) is null.
std::string jsonList(const std::vector<double>& v) {
  std::string s = "[";
  char b[32];
  for (size_t i = 0; i < v.size(); ++i) {
    if (std::isfinite(v[i])) {
      std::snprintf(b, sizeof(b), "%s%.4g", i ? ", " : "", v[i]);
    } else {
      std::snprintf(b, sizeof(b), "%snull", i ? ", " : "");
    }
    s += b;
  }
  return s + "]";
}

const BackendResult* find(const std::vector<BackendResult>& rs, const std::string& name) {
  for (const BackendResult& r : rs) {
    if (r.backend == name && r.ok) return &r;
  }
  return nullptr;
}

// Frames that both a and b detected (*both) and whose detections are equal (*same): ids, corners,
// pose, in order (the chain, fused and fpga backends run the same back end on the same segments).
void sameDetections(const BackendResult& a, const BackendResult& b, int* both, int* same) {
  *both = *same = 0;
  const size_t n = std::min(a.main.outputs.size(), b.main.outputs.size());
  for (size_t f = 0; f < n; ++f) {
    const FrameOutput& x = a.main.outputs[f];
    const FrameOutput& y = b.main.outputs[f];
    if (!x.detected || !y.detected || !x.detections || !y.detections) continue;
    ++*both;
    const auto& dx = x.detections->detections;
    const auto& dy = y.detections->detections;
    bool eq = dx.size() == dy.size();
    for (size_t i = 0; eq && i < dx.size(); ++i) {
      eq = dx[i].id == dy[i].id && dx[i].corners == dy[i].corners && dx[i].pose.pose.pose == dy[i].pose.pose.pose;
    }
    if (eq) ++*same;
  }
}

// The scheduling every thread of this program ran under, and the CPU hold when asked, for the
// report's header.
std::string schedulingText(const Options& opt) {
  std::string text;
  if (opt.realtime == 0)
    text = "normal scheduling";
  else if (!opt.realtime_error.empty())
    text = "normal scheduling (--realtime " + std::to_string(opt.realtime) + " refused: " + opt.realtime_error + ")";
  else
    text = "SCHED_FIFO priority " + std::to_string(opt.realtime);
  return opt.hold_text.empty() ? text : text + ", " + opt.hold_text;
}

void printReport(const Options& opt, const FlightBag& bag, const std::vector<BackendResult>& rs) {
  std::printf("\nbag_bench: %s, %zu frames at %.0f Hz, playback %.2gx, ~threads %d, %d worker threads, "
              "chain inputs %s, camera %s, %s; latency = image stamp -> %s\n",
              opt.bag.c_str(), bag.images.size(), bag.rate_hz, opt.rate, opt.threads, opt.workers,
              opt.inline_chain ? "inline" : "queued", opt.inline_camera ? "inline" : "queued", schedulingText(opt).c_str(),
              opt.queued_monitor ? "arrival at a spinner thread (--queued-monitor)" : "publish");
  std::printf("%-10s %7s %7s %6s %9s %9s %9s %9s %9s %7s %11s %8s %8s %8s\n", "backend", "frames", "dropped",
              "dets", "det_mean", "det_p99", "tf_mean", "tf_p99", "cpu_ms/f", "%core", "max_rate", "pos_cm",
              "pos_p95", "rot_deg");
  for (const BackendResult& r : rs) {
    if (!r.ok) {
      std::printf("%-10s failed: %s\n", r.backend.c_str(), r.error.c_str());
      continue;
    }
    const PassResult& m = r.main;
    char rate[32];
    if (opt.search) {
      std::snprintf(rate, sizeof(rate), "%s%.2fx", r.max_rate_capped ? ">=" : "", r.max_rate_x);
    } else {
      std::snprintf(rate, sizeof(rate), "-");
    }
    std::printf("%-10s %7d %7d %6d %7.2fms %7.2fms %7.2fms %7.2fms %9.2f %6.0f%% %11s %8.2f %8.2f %8.2f\n",
                r.backend.c_str(), m.published, m.dropped, m.detections, mean(m.det_latency_ms),
                percentile(m.det_latency_ms, 99), mean(m.tf_latency_ms), percentile(m.tf_latency_ms, 99),
                1e3 * m.cpu_s / std::max(1, m.published), 100.0 * m.cpu_s / m.wall_s, rate,
                mean(r.pose.pos_cm), percentile(r.pose.pos_cm, 95), mean(r.pose.rot_deg));
  }
  std::printf("(max_rate: playback factor x %.0f Hz with < %.0f%% dropped, as played (fpga: the device model runs in "
              "the feed); pos/rot: tag-relative pose error of tags nearer than %.0f m)\n",
              bag.rate_hz, 100 * kMaxDropFraction, kNearM);
  for (const BackendResult& r : rs) {
    // A feed that falls behind drops nothing: its frames come slower than asked (the device
    // model in the feed, or a pipeline that runs inside the publish call with --inline-camera).
    if (r.ok && r.main.feed_rate_x < kMinFeedFraction * opt.rate)
      std::printf("note: %s's feed played only %.2fx of the %.2gx asked: its latency and drops are those of the "
                  "slower rate\n", r.backend.c_str(), r.main.feed_rate_x, opt.rate);
  }
  bool any_stalls = false;
  for (const BackendResult& r : rs) any_stalls = any_stalls || (r.ok && r.main.stalls_measured);
  if (any_stalls) {
    std::printf("host stalls during each main pass (a SCHED_FIFO thread per CPU at priority %d, above the pipeline, "
                "woken every %.0f ms; a stall: woken over %.0f ms late, the kernel's or the hypervisor's doing):\n",
                opt.realtime + 1, kStallPeriodMs, kStallMs);
    std::printf("%-10s %8s %9s %9s %11s %15s\n", "backend", "stalls", "over 5ms", "longest", "frames hit",
                "det_p99 others");
    for (const BackendResult& r : rs) {
      if (!r.ok || !r.main.stalls_measured) continue;
      const PassResult& m = r.main;
      std::printf("%-10s %8d %9d %7.2fms %11d %13.2fms\n", r.backend.c_str(), m.stalls, m.long_stalls,
                  m.longest_stall_ms, m.frames_hit, percentile(m.det_latency_unhit_ms, 99));
    }
  }
  if (opt.probe.frames > 0) {
    const HostProbe& h = opt.probe;
    std::printf("host jitter (same scheduling, before the backends): a fixed loop over 12 MB of %.2f ms (its fastest run) at "
                "%.0f Hz, %d runs: p50 %.2f ms, p99 %.2f ms (%.2fx the p50), max %.2f ms\n",
                h.min_ms, bag.rate_hz, h.frames, h.p50_ms, h.p99_ms, h.p50_ms > 0 ? h.p99_ms / h.p50_ms : 0.0, h.max_ms);
  }

  if (const BackendResult* ref = find(rs, "apriltag3")) {
    std::printf("\nratios against apriltag3 (same run): <1 is less CPU / latency, >1 is a higher rate\n");
    std::printf("%-10s %10s %12s %10s %10s %10s\n", "backend", "cpu/frame", "det_latency", "max_rate", "detections",
                "pos_err");
    for (const BackendResult& r : rs) {
      if (!r.ok) continue;
      auto ratio = [](double a, double b) { return b > 0 ? a / b : 0.0; };
      std::printf("%-10s %10.2f %12.2f %10.2f %10.2f %10.2f\n", r.backend.c_str(),
                  ratio(r.main.cpu_s / std::max(1, r.main.published), ref->main.cpu_s / std::max(1, ref->main.published)),
                  ratio(mean(r.main.det_latency_ms), mean(ref->main.det_latency_ms)),
                  ratio(r.max_rate_x, ref->max_rate_x),
                  ratio(r.main.detections, ref->main.detections), ratio(mean(r.pose.pos_cm), mean(ref->pose.pos_cm)));
    }
  }

  if (const BackendResult* chain = find(rs, "chain")) {
    std::printf("\nagainst the chain (same run): cpu = pipeline CPU per frame (fpga: decode + back end; its\n"
                "emulated device's model is the FPGA's work, shown apart); same = frames whose detections equal\n"
                "the chain's (ids, corners, pose), of the frames both detected\n");
    std::printf("%-10s %9s %9s %11s %9s %13s\n", "backend", "cpu_ms/f", "vs chain", "device_ms/f", "det_p99",
                "same frames");
    const double chain_cpu = chain->main.cpu_s / std::max(1, chain->main.published);
    for (const BackendResult& r : rs) {
      if (!r.ok) continue;
      const double cpu = r.main.cpu_s / std::max(1, r.main.published);
      int both = 0, same = 0;
      sameDetections(*chain, r, &both, &same);
      char dev[32] = "-";
      if (r.main.device_cpu_s > 0) std::snprintf(dev, sizeof(dev), "%.2f", 1e3 * r.main.device_cpu_s / std::max(1, r.main.published));
      std::printf("%-10s %9.2f %9.2f %11s %7.2fms %6d / %-5d\n", r.backend.c_str(), 1e3 * cpu,
                  chain_cpu > 0 ? cpu / chain_cpu : 0.0, dev, percentile(r.main.det_latency_ms, 99), same, both);
    }
  }

  std::set<std::string> stages;
  for (const BackendResult& r : rs) {
    for (const auto& kv : r.main.stage_ms) stages.insert(kv.first);
  }
  if (!stages.empty()) {
    const char* order[] = {"preprocess", "gradient", "kirsch", "binarize", "segmenter", "quads", "decode", "pose"};
    std::vector<std::string> ordered;
    for (const char* s : order) {
      if (stages.count(s)) ordered.push_back(s);
    }
    for (const std::string& s : stages) {
      if (std::find(ordered.begin(), ordered.end(), s) == ordered.end()) ordered.push_back(s);
    }
    std::printf("\nper-stage time, ms per frame, mean / p99 (stage_timings)\n%-14s", "stage");
    for (const BackendResult& r : rs) std::printf(" %19s", r.backend.c_str());
    std::printf("\n");
    for (const std::string& s : ordered) {
      std::printf("%-14s", s.c_str());
      for (const BackendResult& r : rs) {
        auto it = r.main.stage_ms.find(s);
        if (it == r.main.stage_ms.end()) {
          std::printf(" %19s", "-");
        } else {
          std::printf(" %9.3f / %7.3f", mean(it->second), percentile(it->second, 99));
        }
      }
      std::printf("\n");
    }
  }
  std::fflush(stdout);
}

bool makeDirs(const std::string& dir) {
  std::string path;
  for (size_t i = 0; i <= dir.size(); ++i) {
    if (i == dir.size() || dir[i] == '/') {
      if (!path.empty() && mkdir(path.c_str(), 0755) != 0 && errno != EEXIST) return false;
    }
    if (i < dir.size()) path += dir[i];
  }
  return true;
}

bool writeJson(const Options& opt, const FlightBag& bag, const std::vector<BackendResult>& rs,
               const std::string& path) {
  FILE* f = std::fopen(path.c_str(), "w");
  if (!f) return false;
  std::fprintf(f, "{\n  \"bag\": \"%s\",\n  \"frames\": %zu,\n  \"bag_rate_hz\": %.3f,\n  \"rate\": %.4g,\n",
               opt.bag.c_str(), bag.images.size(), bag.rate_hz, opt.rate);
  std::fprintf(f, "  \"threads\": %d,\n  \"workers\": %d,\n  \"inline_chain\": %s,\n", opt.threads,
               opt.workers, opt.inline_chain ? "true" : "false");
  std::fprintf(f, "  \"realtime_priority\": %d,\n", opt.realtime_error.empty() ? opt.realtime : 0);
  std::fprintf(f, "  \"latency_to\": \"%s\",\n", opt.queued_monitor ? "arrival" : "publish");
  std::fprintf(f, "  \"inline_camera\": %s,\n", opt.inline_camera ? "true" : "false");
  std::fprintf(f, "  \"hold_cpus\": %s,\n", opt.hold_cpus && g_cpu_hold.spinners() > 0 ? "true" : "false");
  std::fprintf(f, "  \"host_probe_ms\": {\"runs\": %d, \"min\": %.4f, \"p50\": %.4f, \"p99\": %.4f, \"max\": %.4f},\n",
               opt.probe.frames, opt.probe.min_ms, opt.probe.p50_ms, opt.probe.p99_ms, opt.probe.max_ms);
  std::fprintf(f, "  \"max_drop_fraction\": %.3f,\n  \"near_m\": %.2f,\n  \"backends\": {", kMaxDropFraction, kNearM);
  bool first = true;
  for (const BackendResult& r : rs) {
    std::fprintf(f, "%s\n    \"%s\": {", first ? "" : ",", r.backend.c_str());
    first = false;
    if (!r.ok) {
      std::fprintf(f, "\"ok\": false, \"error\": \"%s\"}", r.error.c_str());
      continue;
    }
    const PassResult& m = r.main;
    std::fprintf(f,
                 "\"ok\": true, \"published\": %d, \"dropped\": %d, \"detections\": %d, \"frames_with_tags\": %d,\n"
                 "      \"detection_latency_ms\": {\"mean\": %.4f, \"p50\": %.4f, \"p99\": %.4f},\n"
                 "      \"tf_latency_ms\": {\"mean\": %.4f, \"p50\": %.4f, \"p99\": %.4f},\n"
                 "      \"cpu_s\": %.4f, \"wall_s\": %.4f, \"cpu_ms_per_frame\": %.4f, \"core_percent\": %.2f,\n"
                 "      \"device_cpu_ms_per_frame\": %.4f,\n"
                 "      \"max_rate_x\": %.4f, \"max_rate_hz\": %.2f, \"max_rate_capped\": %s,\n"
                 "      \"position_error_cm\": {\"mean\": %.4f, \"p50\": %.4f, \"p95\": %.4f, \"n\": %zu, \"all_mean\": %.4f},\n"
                 "      \"rotation_error_deg\": {\"mean\": %.4f, \"p50\": %.4f, \"p95\": %.4f},\n"
                 "      \"tf_position_error_cm\": {\"mean\": %.4f, \"p95\": %.4f, \"n\": %zu},\n"
                 "      \"stage_ms\": {",
                 m.published, m.dropped, m.detections, m.frames_with_tags, mean(m.det_latency_ms),
                 percentile(m.det_latency_ms, 50), percentile(m.det_latency_ms, 99), mean(m.tf_latency_ms),
                 percentile(m.tf_latency_ms, 50), percentile(m.tf_latency_ms, 99), m.cpu_s, m.wall_s,
                 1e3 * m.cpu_s / std::max(1, m.published), 100.0 * m.cpu_s / m.wall_s,
                 1e3 * m.device_cpu_s / std::max(1, m.published), r.max_rate_x,
                 r.max_rate_x * bag.rate_hz, r.max_rate_capped ? "true" : "false", mean(r.pose.pos_cm),
                 percentile(r.pose.pos_cm, 50), percentile(r.pose.pos_cm, 95), r.pose.pos_cm.size(),
                 mean(r.pose.pos_cm_all), mean(r.pose.rot_deg), percentile(r.pose.rot_deg, 50),
                 percentile(r.pose.rot_deg, 95), mean(r.pose.tf_pos_cm), percentile(r.pose.tf_pos_cm, 95),
                 r.pose.tf_pos_cm.size());
    bool fs = true;
    for (const auto& kv : m.stage_ms) {
      std::fprintf(f, "%s\"%s\": {\"mean\": %.4f, \"p99\": %.4f}", fs ? "" : ", ", kv.first.c_str(),
                   mean(kv.second), percentile(kv.second, 99));
      fs = false;
    }
    std::fprintf(f, "},\n");
    if (m.stalls_measured)
      std::fprintf(f,
                   "      \"host_stalls\": {\"stalls\": %d, \"over_5ms\": %d, \"longest_ms\": %.3f, \"frames_hit\": %d, "
                   "\"det_p99_ms_others\": %.4f},\n",
                   m.stalls, m.long_stalls, m.longest_stall_ms, m.frames_hit, percentile(m.det_latency_unhit_ms, 99));
    std::fprintf(f, "      \"detection_latency_ms_all\": %s}", jsonList(m.det_latency_ms).c_str());
  }
  std::fprintf(f, "\n  }\n}\n");
  return std::fclose(f) == 0;
}

// Estimated vs true camera position (each detection's tag-relative pose composed with the tag's
// place on the floor) and the tag-relative position error, over time.
Status writeTrackPlot(const FlightBag& bag, const std::vector<BackendResult>& rs, const std::string& path) {
  std::vector<PlotPanel> panels(4);
  const char* axes[3] = {"x", "y", "z"};
  for (int a = 0; a < 3; ++a) panels[a].title = std::string("camera ") + axes[a] + " in map (m)";
  panels[3].title = "tag-relative position error (cm, clipped at 20)";
  const double t0 = bag.stamps_s.empty() ? 0.0 : bag.stamps_s.front();
  for (int a = 0; a < 3; ++a) {
    PlotSeries truth{"truth", cv::Scalar(0, 0, 0), true, {}, {}};
    for (size_t f = 0; f < bag.stamps_s.size(); ++f) {
      if (!bag.has_truth[f]) continue;
      truth.t.push_back(bag.stamps_s[f] - t0);
      truth.v.push_back(bag.map_from_camera[f].translation()[a]);
    }
    panels[a].series.push_back(truth);
  }
  for (const BackendResult& r : rs) {
    if (!r.ok) continue;
    std::vector<PlotSeries> est(4, PlotSeries{r.backend, backendColor(r.backend), false, {}, {}});
    for (size_t f = 0; f < r.main.outputs.size() && f < bag.stamps_s.size(); ++f) {
      const FrameOutput& o = r.main.outputs[f];
      if (!o.detected || !o.detections) continue;
      for (const TagDetection& d : o.detections->detections) {
        if (!d.pose_valid || d.id.size() != 1) continue;
        Eigen::Vector3d p;
        if (!cameraPositionFromTag(bag, d.id[0], detectionPose(d), &p)) continue;
        for (int a = 0; a < 3; ++a) {
          est[a].t.push_back(bag.stamps_s[f] - t0);
          est[a].v.push_back(p[a]);
        }
        PoseError e;
        if (poseError(bag, static_cast<int>(f), d, &e)) {
          est[3].t.push_back(bag.stamps_s[f] - t0);
          est[3].v.push_back(std::min(20.0, 100.0 * e.position_m));
        }
      }
    }
    for (int a = 0; a < 4; ++a) panels[a].series.push_back(est[a]);
  }
  return writePlot(path, "ravven_tag flight: estimated vs true camera position", panels);
}

void writeOutputs(const Options& opt, const FlightBag& bag, const std::vector<BackendResult>& rs) {
  if (!makeDirs(opt.out)) {
    std::fprintf(stderr, "[bag_bench] cannot create %s: %s\n", opt.out.c_str(), std::strerror(errno));
    return;
  }
  const std::string json = opt.out + "/bag_bench.json", png = opt.out + "/flight_track.png";
  if (!writeJson(opt, bag, rs, json)) std::fprintf(stderr, "[bag_bench] cannot write %s\n", json.c_str());
  const Status st = writeTrackPlot(bag, rs, png);
  if (!st.ok()) std::fprintf(stderr, "[bag_bench] %s\n", st.toString().c_str());
  std::printf("\nwrote %s and %s\n", json.c_str(), png.c_str());
}

// ---- monitor mode ---------------------------------------------------------------------------

int runMonitor(const Options& opt, const FlightBag& bag) {
  ros::NodeHandle nh;
  const int frames = static_cast<int>(bag.stamps_s.size());
  OutputMonitor mon(nh, opt.monitor_ns, opt.camera_frame, "tag_", frames);
  std::unordered_map<uint64_t, int> frame_of;
  for (int f = 0; f < frames; ++f) frame_of[bag.stamps[f].toNSec()] = f;
  std::mutex mutex;
  int first_seen = -1, images_seen = 0;
  ros::WallTime first_arrival, last_image = ros::WallTime::now();
  const std::string ns = opt.monitor_ns.empty() || opt.monitor_ns.back() == '/' ? opt.monitor_ns : opt.monitor_ns + "/";
  // The image's arrival here stands in for its publication (rosbag play keeps the bag's stamps).
  ros::Subscriber image_sub = nh.subscribe<sensor_msgs::Image>(
      bag.image_topic, 20, [&](const sensor_msgs::ImageConstPtr& img) {
        auto it = frame_of.find(img->header.stamp.toNSec());
        if (it == frame_of.end()) return;
        mon.expect(it->second, img->header.stamp, ros::Time::now());
        std::lock_guard<std::mutex> lock(mutex);
        if (first_seen < 0) first_seen = it->second, first_arrival = ros::WallTime::now();
        ++images_seen;
        last_image = ros::WallTime::now();
      });
  std::fprintf(stderr, "[bag_bench] monitoring %stag_detections (bag %s, %d frames); stops 3 s after the last image (60 s without any)\n",
               ns.c_str(), opt.bag.c_str(), frames);
  int printed = 0;
  std::vector<FrameOutput> outs;
  while (ros::ok()) {
    ros::WallDuration(0.1).sleep();
    outs = mon.outputs();
    // One line per frame as it arrives (every 6th frame: 10 lines a second at 60 Hz).
    for (; printed < frames; ++printed) {
      const FrameOutput& o = outs[printed];
      if (!o.published) {
        bool later = false;
        for (int k = printed + 1; k < frames && !later; ++k) later = outs[k].detected;
        if (!later) break;
        continue;
      }
      if (!o.detected) {
        bool later = false;
        for (int k = printed + 1; k < frames && !later; ++k) later = outs[k].detected;
        if (!later) break;
        continue;
      }
      if (printed % 6 != 0 || !o.detections) continue;
      std::string ids;
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      int n = 0;
      for (const TagDetection& d : o.detections->detections) {
        if (d.id.empty()) continue;
        ids += (ids.empty() ? "" : ",") + std::to_string(d.id[0]);
        Eigen::Vector3d p;
        if (d.pose_valid && cameraPositionFromTag(bag, d.id[0], detectionPose(d), &p)) sum += p, ++n;
      }
      const Eigen::Vector3d truth = bag.has_truth[printed] ? Eigen::Vector3d(bag.map_from_camera[printed].translation())
                                                           : Eigen::Vector3d::Zero();
      if (n > 0) {
        const Eigen::Vector3d est = sum / n;
        std::printf("t=%6.2f s  %2zu tags [%s]  camera (%6.3f %6.3f %5.3f) m  truth (%6.3f %6.3f %5.3f)  "
                    "err %5.1f cm  latency %5.1f ms\n",
                    bag.stamps_s[printed] - bag.stamps_s[0], o.detections->detections.size(), ids.c_str(),
                    est.x(), est.y(), est.z(), truth.x(), truth.y(), truth.z(), 100.0 * (est - truth).norm(),
                    1e3 * o.detection_latency_s);
      } else {
        std::printf("t=%6.2f s  %2zu tags [%s]  latency %5.1f ms\n", bag.stamps_s[printed] - bag.stamps_s[0],
                    o.detections->detections.size(), ids.c_str(), 1e3 * o.detection_latency_s);
      }
      std::fflush(stdout);
    }
    std::lock_guard<std::mutex> lock(mutex);
    if (images_seen > 0 && (ros::WallTime::now() - last_image).toSec() > 3.0) break;
    if (images_seen == 0 && (ros::WallTime::now() - last_image).toSec() > 60.0) {
      std::fprintf(stderr, "[bag_bench] no image on %s within 60 s\n", bag.image_topic.c_str());
      break;
    }
  }
  mon.drain(0.5, 2.0);
  BackendResult r;
  r.backend = opt.monitor_ns.empty() ? "pipeline" : opt.monitor_ns;
  r.ok = true;
  summarize(mon.outputs(), &r.main);
  r.main.stage_ms = mon.stageMs();
  r.main.wall_s = std::max(1e-6, (mon.lastArrival() - first_arrival).toSec());
  poseStats(bag, r.main, &r.pose);
  std::printf("\n%s: %d images, %d with detections back (%d dropped), %d detections, achieved %.1f Hz\n"
              "latency image arrival -> tag_detections: mean %.2f ms, p99 %.2f ms; -> tf: mean %.2f ms, p99 %.2f ms\n"
              "tag-relative position error (tags < %.0f m): mean %.2f cm, p95 %.2f cm; rotation mean %.2f deg\n",
              r.backend.c_str(), r.main.published, r.main.detected, r.main.dropped, r.main.detections,
              r.main.detected / r.main.wall_s, mean(r.main.det_latency_ms), percentile(r.main.det_latency_ms, 99),
              mean(r.main.tf_latency_ms), percentile(r.main.tf_latency_ms, 99), kNearM, mean(r.pose.pos_cm),
              percentile(r.pose.pos_cm, 95), mean(r.pose.rot_deg));
  // The detection latency here is from arrival, not from the stamp.
  Options o = opt;
  o.rate = 1.0;
  writeOutputs(o, bag, {r});
  return r.main.published > 0 ? 0 : 1;
}

// --rounds N: CPU per frame and detection latency p99 of each backend in each round, the medians,
// and per round the CPU of each backend against the chain's of the same round. Why: on a shared
// machine one run's figures move by 20% and more from run to run (a neighbour's load, frequency);
// backends run in turn within a round see about the same machine, so the ratio of a round is
// steadier than any one figure, and the median over rounds steadier still.
struct RoundFigures {
  std::vector<double> cpu_ms, det_p99_ms;
  std::vector<double> long_stalls, det_p99_others_ms;  // NaN where no stall monitor ran
};

// Of the finite values (a failed round is NaN); 0 when there are none.
double median(std::vector<double> v) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// num[i] / den[i] for the rounds where both ran (finite) and den[i] > 0.
std::vector<double> roundRatios(const std::vector<double>& num, const std::vector<double>& den) {
  std::vector<double> q;
  for (std::size_t i = 0; i < num.size() && i < den.size(); ++i)
    if (std::isfinite(num[i]) && std::isfinite(den[i]) && den[i] > 0) q.push_back(num[i] / den[i]);
  return q;
}

void printRounds(const Options& opt, const std::vector<std::string>& order,
                 const std::map<std::string, RoundFigures>& rounds) {
  const auto chain = rounds.find("chain");
  std::printf("\nover %d rounds (every backend once per round, in turn): cpu ms/frame and det_p99 ms per round, "
              "median; vs chain = cpu / the chain's cpu of the same round, median over rounds\n",
              opt.rounds);
  for (const std::string& b : order) {
    const auto it = rounds.find(b);
    if (it == rounds.end()) continue;
    const RoundFigures& r = it->second;
    std::string cpu, p99, vs;
    char buf[32];
    for (std::size_t i = 0; i < r.cpu_ms.size(); ++i) {
      std::snprintf(buf, sizeof(buf), " %6.2f", r.cpu_ms[i]);
      cpu += buf;
      std::snprintf(buf, sizeof(buf), " %6.2f", r.det_p99_ms[i]);
      p99 += buf;
    }
    const std::vector<double> ratios =
        chain != rounds.end() ? roundRatios(r.cpu_ms, chain->second.cpu_ms) : std::vector<double>();
    if (!ratios.empty()) std::snprintf(buf, sizeof(buf), "%.3f", median(ratios)), vs = buf;
    std::printf("%-10s cpu%s  median %6.2f | det_p99%s  median %6.2f | vs chain %s\n", b.c_str(), cpu.c_str(),
                median(r.cpu_ms), p99.c_str(), median(r.det_p99_ms), vs.empty() ? "-" : vs.c_str());
  }
  bool any_stalls = false;
  for (const auto& kv : rounds)
    for (double x : kv.second.long_stalls) any_stalls = any_stalls || std::isfinite(x);
  if (any_stalls) {
    std::printf("host stalls over %.0f ms per round, and det_p99 of the frames no stall met (host-stall monitor):\n",
                kLongStallMs);
    for (const std::string& b : order) {
      const auto it = rounds.find(b);
      if (it == rounds.end()) continue;
      std::string n, p;
      char buf[32];
      for (std::size_t i = 0; i < it->second.long_stalls.size(); ++i) {
        std::snprintf(buf, sizeof(buf), " %4.0f", it->second.long_stalls[i]);
        n += buf;
        std::snprintf(buf, sizeof(buf), " %6.2f", it->second.det_p99_others_ms[i]);
        p += buf;
      }
      std::printf("%-10s stalls%s | det_p99 others%s  median %6.2f\n", b.c_str(), n.c_str(), p.c_str(),
                  median(it->second.det_p99_others_ms));
    }
  }
  const auto fused = rounds.find("fused");
  if (chain != rounds.end() && fused != rounds.end()) {
    const std::vector<double> q = roundRatios(chain->second.cpu_ms, fused->second.cpu_ms);
    std::string each;
    for (double x : q) {
      char buf[32];
      std::snprintf(buf, sizeof(buf), " %.3f", x);
      each += buf;
    }
    std::printf("chain / fused cpu per round:%s; median %.3f\n", each.c_str(), median(q));
  }
  const std::string path = opt.out + "/bag_bench_rounds.json";
  if (FILE* f = std::fopen(path.c_str(), "w")) {
    std::fprintf(f, "{\n  \"rounds\": %d,\n  \"backends\": {", opt.rounds);
    bool first = true;
    for (const std::string& b : order) {
      const auto it = rounds.find(b);
      if (it == rounds.end()) continue;
      std::fprintf(f,
                   "%s\n    \"%s\": {\"cpu_ms_per_frame\": %s, \"det_p99_ms\": %s, \"host_stalls_over_5ms\": %s, "
                   "\"det_p99_ms_others\": %s}",
                   first ? "" : ",", b.c_str(), jsonList(it->second.cpu_ms).c_str(),
                   jsonList(it->second.det_p99_ms).c_str(), jsonList(it->second.long_stalls).c_str(),
                   jsonList(it->second.det_p99_others_ms).c_str());
      first = false;
    }
    std::fprintf(f, "\n  }\n}\n");
    std::fclose(f);
    std::printf("wrote %s\n", path.c_str());
  }
}

void usage(FILE* f) {
  std::fprintf(f,
               "usage: rosrun ravven_tag bag_bench BAG [--backend chain|fused|apriltag3|fpga|all|B1,B2..] [--rate R]\n"
               "                                   [--out DIR] [--frames N] [--search-frames N] [--no-search]\n"
               "                                   [--threads N] [--workers N] [--queue-size N] [--queued-chain] [--tag-size M]\n"
               "                                   [--families F] [--rounds N] [--stage-frames N] [--realtime P]\n"
               "                                   [--queued-monitor] [--inline-camera] [--probe-frames N] [--no-stall-monitor]\n"
               "                                   [--hold-cpus]\n"
               "       rosrun ravven_tag bag_bench BAG --monitor NS [--out DIR]\n"
               "Needs a running ROS master (roscore); run it with rosrun.\n"
               "Plays BAG (e.g. from make_flight_bag) through the real nodelets of each backend (all four by\n"
               "default, one after the other, loaded in this process as pipeline.launch loads them) at R times\n"
               "the bag's rate (default 1), restamped with the current time, and reports: latency image stamp ->\n"
               "tag_detections and -> tf (mean, p99), frames dropped, CPU (ms per frame, %% of one core, this\n"
               "program's publishing excluded), per-stage times, the highest rate with < 5%% dropped (doubling from\n"
               "1x, then bisection, over --search-frames frames; a rate the feed could not play does not count:\n"
               "for fpga the feed runs the device model, so its rate is the host's with the model), detections,\n"
               "and the tag-relative pose error\n"
               "against the bag's ground truth tf. Ratios against apriltag3. Writes DIR/bag_bench.json and\n"
               "DIR/flight_track.png (default DIR: bag_bench_out).\n"
               "--threads N: ~threads of every nodelet (apriltag3: ~nthreads), default 2 (as pipeline.launch); --workers N: the\n"
               "manager's callback threads (num_worker_threads), default 4.\n"
               "--queued-chain: the chain's stages 2..5 take their inputs through the manager's queues\n"
               "(pipeline.launch inline_chain:=false) instead of running inside their upstream's publish.\n"
               "--stage-frames N: the per-stage table comes from a pass of its own over the first N frames, the only\n"
               "pass that listens to the stages' stage_timings (default: as many frames as the main pass; 0: no table).\n"
               "The CPU and latency figures come from the main pass, which does not listen to them (as a deployment).\n"
               "Latency is taken at the publish call: this program's subscriptions to tag_detections and /tf\n"
               "run inline, in the publishing thread (intra-process). --queued-monitor hands them to a spinner\n"
               "thread instead (what a subscriber with its own queue sees: one hand-over more).\n"
               "--probe-frames N: before the backends, a fixed loop of about 4 ms over 12 MB is run N times at the bag's\n"
               "rate in the same scheduling (default 300, 0: none); its p50 / p99 / max is the machine's own jitter,\n"
               "the floor under every latency p99 here.\n"
               "--inline-camera: the first nodelet (Preprocess, Detector, AprilTag3Detector) takes the image and\n"
               "camera_info inside this program's publish call, as from a camera driver nodelet in the same\n"
               "manager (pipeline.launch inline_camera:=true): no hand-over through the manager's threads.\n"
               "--hold-cpus: keep every CPU from going idle for the whole run (pipeline.launch hold_cpus:=true, the\n"
               "ravven_tag/CpuHold nodelet): one SCHED_IDLE spinner per CPU, which any other thread preempts, and a\n"
               "0 us PM QoS request where /dev/cpu_dma_latency may be written. For a VM, whose idle virtual CPUs the\n"
               "host takes back (waking them again took milliseconds on the development VM), or an x86 with deep\n"
               "C-states. The spinners' CPU (the idle time) is not counted as the pipeline's.\n"
               "--realtime P: run every thread of this program (the nodelets' included) under SCHED_FIFO at\n"
               "priority P (1..99), as pipeline.launch realtime_priority:=P runs the manager; needs root or\n"
               "CAP_SYS_NICE (otherwise a warning, and the run goes on with normal scheduling). With P < 99 a\n"
               "host-stall monitor runs beside each main pass: one thread per CPU at priority P + 1, woken every\n"
               "2 ms; a wake-up over 1 ms late is a stall of the machine itself (kernel, hypervisor), which no\n"
               "thread of this program can cause. Reported: stalls, those over 5 ms, the longest, the frames\n"
               "whose latency met one, and the det_p99 of the others (--no-stall-monitor: none).\n"
               "--rounds N: run the backends N times in turn (the rate search in the first round only); the tables\n"
               "are the first round's, then CPU and det_p99 per round with medians and, per round, each backend's\n"
               "CPU against the chain's of the same round (steadier than one run on a shared machine).\n"
               "fpga: FpgaFrontend + QuadDecodePose on an emulated device file that this program writes with the\n"
               "bit-exact model (the FPGA's work: its CPU is reported apart as device ms/f, not in cpu_ms/f).\n"
               "--monitor NS: load nothing, publish nothing; watch the bag's image topic and NS/tag_detections of a\n"
               "pipeline fed by `rosbag play BAG` (demo.launch), print the detections and the camera track, then the\n"
               "same summary, JSON and plot (latency from the image's arrival here).\n");
}

bool number(const char* s, double* v) {
  char* end = nullptr;
  *v = std::strtod(s, &end);
  return *s != '\0' && *end == '\0' && std::isfinite(*v);
}

}  // namespace

// The host-jitter probe: a loop calibrated to about `ms` on its fastest run, then `frames` runs
// at `rate_hz`, each timed.
static HostProbe probeHost(int frames, double ms, double rate_hz) {
  HostProbe h;
  if (frames <= 0) return h;
  // Reads and writes a 12 MB buffer as the front end's planes are (a loop in registers alone
  // misses the cache and memory interference that a shared host adds).
  std::vector<uint32_t> buf(3u << 20, 1u);
  volatile uint64_t sink = 0;
  auto loop = [&](uint64_t n) {
    uint32_t x = 0x9e3779b9u;
    const std::size_t size = buf.size();
    for (uint64_t i = 0, j = 0; i < n; ++i, j = j + 1 == size ? 0 : j + 1) {
      x = x * 1664525u + buf[j];
      buf[j] = x >> 7;
    }
    sink = sink + x;
  };
  auto timed = [&](uint64_t n) {
    const ros::WallTime t0 = ros::WallTime::now();
    loop(n);
    return 1e3 * (ros::WallTime::now() - t0).toSec();
  };
  uint64_t n = 100000;
  double best = 1e9;
  for (int k = 0; k < 5; ++k) best = std::min(best, timed(n));
  n = static_cast<uint64_t>(static_cast<double>(n) * ms / std::max(1e-3, best));
  std::vector<double> t;
  const ros::WallTime start = ros::WallTime::now();
  for (int k = 0; k < frames && ros::ok(); ++k) {
    const ros::WallDuration wait = start + ros::WallDuration(k / rate_hz) - ros::WallTime::now();
    if (wait > ros::WallDuration(0)) wait.sleep();
    t.push_back(timed(n));
  }
  h.frames = static_cast<int>(t.size());
  h.min_ms = t.empty() ? 0 : *std::min_element(t.begin(), t.end());
  h.p50_ms = percentile(t, 50);
  h.p99_ms = percentile(t, 99);
  h.max_ms = t.empty() ? 0 : *std::max_element(t.begin(), t.end());
  return h;
}

// SCHED_FIFO at `priority` for the calling thread; the threads it starts afterwards (ROS's, the
// nodelet manager's, the row-band pool's) inherit it. "" on success, else the reason.
static std::string applyRealtime(int priority) {
  sched_param p{};
  p.sched_priority = priority;
  if (sched_setscheduler(0, SCHED_FIFO, &p) != 0) return std::strerror(errno);
  return "";
}

int main(int argc, char** argv) {
  // --realtime first, before ros::init starts any thread, so that every thread inherits it.
  int realtime = 0;
  std::string realtime_error;
  for (int i = 1; i + 1 < argc; ++i) {
    double v = 0.0;
    if (std::string(argv[i]) != "--realtime") continue;
    if (!number(argv[i + 1], &v) || v < 1 || v > 99 || v != std::floor(v)) {
      std::fprintf(stderr, "bag_bench: --realtime needs a priority 1..99\n");
      return 2;
    }
    realtime = static_cast<int>(v);
    realtime_error = applyRealtime(realtime);
    if (!realtime_error.empty())
      std::fprintf(stderr, "[bag_bench] warning: SCHED_FIFO priority %d refused (%s); normal scheduling\n", realtime,
                   realtime_error.c_str());
  }
  ros::init(argc, argv, "bag_bench", ros::init_options::NoSigintHandler);
  Options opt;
  opt.realtime = realtime;
  opt.realtime_error = realtime_error;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](double lo, double hi, double* v) {
      if (i + 1 >= argc || !number(argv[i + 1], v) || *v < lo || *v > hi) {
        std::fprintf(stderr, "bag_bench: %s needs a number in [%g, %g]\n", a.c_str(), lo, hi);
        std::exit(2);
      }
      ++i;
    };
    auto text = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bag_bench: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    double v = 0.0;
    if (a == "-h" || a == "--help") {
      usage(stdout);
      return 0;
    } else if (a == "--backend") {
      const std::string b = text();
      opt.backends.clear();
      // One backend, a comma-separated list (run in that order), or all.
      for (std::size_t at = 0; at <= b.size();) {
        const std::size_t comma = std::min(b.find(',', at), b.size());
        const std::string one = b.substr(at, comma - at);
        at = comma + 1;
        if (one == "all") {
          for (const char* x : {"chain", "fused", "apriltag3", "fpga"}) opt.backends.push_back(x);
        } else if (!backendNodelets(one).empty()) {
          opt.backends.push_back(one);
        } else {
          std::fprintf(stderr, "bag_bench: unknown backend '%s' (chain, fused, apriltag3, fpga, all, or a comma list)\n",
                       one.c_str());
          return 2;
        }
      }
    } else if (a == "--rate") {
      value(1e-3, 1e3, &opt.rate);
    } else if (a == "--out") {
      opt.out = text();
    } else if (a == "--monitor") {
      opt.monitor_ns = text();
    } else if (a == "--frames") {
      value(1, 1e7, &v), opt.frames = static_cast<int>(v);
    } else if (a == "--search-frames") {
      value(10, 1e7, &v), opt.search_frames = static_cast<int>(v);
    } else if (a == "--no-search") {
      opt.search = false;
    } else if (a == "--realtime") {
      value(1, 99, &v);  // applied above, before ros::init
    } else if (a == "--probe-frames") {
      value(0, 1e6, &v), opt.probe_frames = static_cast<int>(v);
    } else if (a == "--no-stall-monitor") {
      opt.stall_monitor = false;
    } else if (a == "--inline-camera") {
      opt.inline_camera = true;
    } else if (a == "--hold-cpus") {
      opt.hold_cpus = true;
    } else if (a == "--queued-monitor") {
      opt.queued_monitor = true;
    } else if (a == "--queued-chain") {
      opt.inline_chain = false;
    } else if (a == "--threads") {
      value(1, 64, &v), opt.threads = static_cast<int>(v);
    } else if (a == "--workers") {
      value(1, 64, &v), opt.workers = static_cast<int>(v);
    } else if (a == "--queue-size") {
      value(1, 1000, &v), opt.queue_size = static_cast<int>(v);
    } else if (a == "--tag-size") {
      value(1e-3, 100, &opt.tag_size);
    } else if (a == "--stage-frames") {
      value(0, 1e9, &v), opt.stage_frames = static_cast<int>(v);
    } else if (a == "--rounds") {
      value(1, 100, &v), opt.rounds = static_cast<int>(v);
    } else if (a == "--families") {
      opt.families = text();
    } else if (!a.empty() && a[0] == '-') {
      std::fprintf(stderr, "bag_bench: unknown option %s\n", a.c_str());
      usage(stderr);
      return 2;
    } else if (opt.bag.empty()) {
      opt.bag = a;
    } else {
      std::fprintf(stderr, "bag_bench: one bag only\n");
      return 2;
    }
  }
  if (opt.bag.empty()) {
    usage(stderr);
    return 2;
  }
  if (!ros::master::check()) {
    std::fprintf(stderr, "bag_bench: no ROS master at %s (start roscore first)\n", ros::master::getURI().c_str());
    return 1;
  }
  FlightBag bag;
  std::fprintf(stderr, "[bag_bench] reading %s\n", opt.bag.c_str());
  Status st = readFlightBag(opt.bag, "", opt.monitor_ns.empty(), &bag);
  if (!st.ok()) {
    std::fprintf(stderr, "bag_bench: %s\n", st.toString().c_str());
    return 1;
  }
  if (!(bag.rate_hz > 0.0)) bag.rate_hz = 60.0;
  ros::AsyncSpinner spinner(2);
  spinner.start();
  if (!opt.monitor_ns.empty()) return runMonitor(opt, bag);

  if (opt.hold_cpus) {
    const Status hs = g_cpu_hold.start();
    if (hs.ok()) {
      opt.hold_text = "CPUs held (" + std::to_string(g_cpu_hold.spinners()) + " SCHED_IDLE spinners" +
                      (g_cpu_hold.latencyRequestHeld() ? ", PM QoS 0 us)" : ")");
    } else {
      std::fprintf(stderr, "[bag_bench] warning: --hold-cpus: %s; the CPUs are not held\n", hs.message.c_str());
    }
  }
  if (opt.probe_frames > 0) {
    std::fprintf(stderr, "[bag_bench] host-jitter probe: %d runs of a fixed loop at %.0f Hz\n", opt.probe_frames,
                 bag.rate_hz);
    opt.probe = probeHost(opt.probe_frames, kProbeMs, bag.rate_hz);
  }
  ros::NodeHandle("~").setParam("num_worker_threads", opt.workers);
  std::vector<BackendResult> results;
  std::map<std::string, RoundFigures> rounds;
  {
    nodelet::Loader loader(false);
    for (int round = 0; round < opt.rounds && ros::ok(); ++round) {
      Options o = opt;
      if (round > 0) o.search = false, o.stage_frames = 0;  // the tables are the first round's
      if (opt.rounds > 1) std::fprintf(stderr, "[bag_bench] round %d of %d\n", round + 1, opt.rounds);
      for (const std::string& b : opt.backends) {
        if (!ros::ok()) break;
        BackendResult r = benchBackend(o, bag, &loader, b);
        if (!r.ok) std::fprintf(stderr, "[bag_bench] %s: %s\n", b.c_str(), r.error.c_str());
        // A failed run keeps its round's place (NaN), so that round i of every backend lines up.
        const double nan = std::numeric_limits<double>::quiet_NaN();
        rounds[b].cpu_ms.push_back(r.ok ? 1e3 * r.main.cpu_s / std::max(1, r.main.published) : nan);
        rounds[b].det_p99_ms.push_back(r.ok ? percentile(r.main.det_latency_ms, 99) : nan);
        const bool st = r.ok && r.main.stalls_measured;
        rounds[b].long_stalls.push_back(st ? r.main.long_stalls : nan);
        rounds[b].det_p99_others_ms.push_back(st ? percentile(r.main.det_latency_unhit_ms, 99) : nan);
        if (round == 0) results.push_back(std::move(r));
      }
    }
  }
  printReport(opt, bag, results);
  writeOutputs(opt, bag, results);
  if (opt.rounds > 1) printRounds(opt, opt.backends, rounds);
  spinner.stop();
  g_cpu_hold.stop();
  for (const BackendResult& r : results) {
    if (!r.ok) return 1;
  }
  return 0;
}
