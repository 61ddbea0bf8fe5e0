// The `detect` tool (see detect_tool.h).
#include "common/detect_tool.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/image_io.h"
#include "ravven_tag/apriltag3_reference.h"
#include "ravven_tag/detector.h"
#include "ravven_tag/parallel.h"
#include "ravven_tag/pose.h"

namespace ravven_tag {
namespace tools {
namespace {

constexpr const char* kTool = "detect";

struct Args {
  std::vector<std::string> images;
  std::vector<std::string> families;
  std::string backend = "ravven";
  bool has_camera = false;
  CameraIntrinsics camera;
  double tag_size = 0;
  int max_hamming = 2;
  int repeat = 1;
  int threads = 1;
  int decimate = -1;  // --decimate N; -1: each backend's default
  bool symmetric_kirsch = false;
  int threshold_cap_q8 = BinarizeOptions().threshold_cap_q8;  // --threshold-cap F, Q8
  int max_quads = -1;        // --max-quads N; -1: QuadOptions' default
  bool json = false;
  bool help = false;
  std::string annotate_dir;  // --annotate DIR: a picture of the detections per image
};

void printUsage(std::ostream& os) {
  os << "usage: detect [--family F]... [--backend ravven|apriltag3] [--camera fx,fy,cx,cy[,k1,k2,p1,p2,k3]]\n"
        "              [--tag-size M] [--max-hamming N] [--repeat N] [--threads N] [--decimate N] [--json]\n"
        "              [--annotate DIR] [--symmetric-kirsch] [--threshold-cap F] [--max-quads N]\n"
        "              IMAGE...\n"
        "  One line per detection: FILE ID HAMMING MARGIN x0 y0 x1 y1 x2 y2 x3 y3 [tx ty tz qx qy qz qw]\n"
        "  (corners as AprilTag 3's p[0..3]: pixel centres at +0.5; pose with --camera and --tag-size).\n"
        "  --annotate DIR writes DIR/<image stem>_detections.png: outlines, ids, corner 0 marked.\n"
        "  --threads N: threads per frame (1..8, default 1; ravven: front end and quad refinement;\n"
        "  apriltag3: its nthreads).\n"
        "  --decimate N: ravven: 0 (default) decimates only images above 2048x2048, by the smallest\n"
        "  factor that fits; 1..8 always by N (quads are refined and decoded on the full image either way);\n"
        "  apriltag3: its quad_decimate (default 1 here).\n"
        "  --symmetric-kirsch: ravven's Kirsch planes the same in every orientation (KirschOptions).\n"
        "  --threshold-cap F: ravven's binarize thresholds at most F (0..0.5) of a step edge's response\n"
        "  over the frame's gray range (BinarizeOptions::threshold_cap_q8): for frames full of edges\n"
        "  (checkerboard or tiled floors, grids, fine texture); default 0.24, 0 = off.\n"
        "  --max-quads N: ravven's most quads a frame (QuadOptions::max_quads, default 1024). A frame\n"
        "  that reaches it, or the segment or label capacity, gets a note on stderr.\n"
        "  Families: ";
  const auto names = TagFamily::knownNames();
  for (std::size_t i = 0; i < names.size(); ++i) os << (i ? ", " : "") << names[i];
  os << " (default tag36h11; repeat --family or separate with commas).\n";
}

bool parseNumberList(const std::string& s, std::vector<double>* v) {
  v->clear();
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double x = std::strtod(item.c_str(), &end);
    if (item.empty() || end == nullptr || *end != '\0' || !std::isfinite(x)) return false;
    v->push_back(x);
  }
  return !v->empty();
}

bool parseArgs(int argc, char** argv, Args* a, std::string* error) {
  for (int i = 1; i < argc; ++i) {
    const std::string opt = argv[i];
    auto value = [&](std::string* v) {
      if (i + 1 >= argc) {
        *error = "option " + opt + " needs a value";
        return false;
      }
      *v = argv[++i];
      return true;
    };
    std::string v;
    if (opt == "-h" || opt == "--help") {
      a->help = true;
    } else if (opt == "--json") {
      a->json = true;
    } else if (opt == "--annotate") {
      if (!value(&a->annotate_dir)) return false;
    } else if (opt == "--family") {
      if (!value(&v)) return false;
      std::stringstream ss(v);
      std::string f;
      while (std::getline(ss, f, ',')) if (!f.empty()) a->families.push_back(f);
    } else if (opt == "--backend") {
      if (!value(&a->backend)) return false;
      if (a->backend != "ravven" && a->backend != "apriltag3") {
        *error = "unknown backend '" + a->backend + "' (ravven or apriltag3)";
        return false;
      }
    } else if (opt == "--camera") {
      if (!value(&v)) return false;
      std::vector<double> n;
      if (!parseNumberList(v, &n) || (n.size() != 4 && n.size() != 9) || !(n[0] > 0) || !(n[1] > 0)) {
        *error = "--camera takes fx,fy,cx,cy or fx,fy,cx,cy,k1,k2,p1,p2,k3 with fx, fy > 0, got '" + v + "'";
        return false;
      }
      a->has_camera = true;
      a->camera.fx = n[0], a->camera.fy = n[1], a->camera.cx = n[2], a->camera.cy = n[3];
      for (std::size_t k = 4; k < n.size(); ++k) a->camera.dist[k - 4] = n[k];
    } else if (opt == "--tag-size") {
      if (!value(&v)) return false;
      std::vector<double> n;
      if (!parseNumberList(v, &n) || n.size() != 1 || !(n[0] > 0)) {
        *error = "--tag-size takes a positive length in metres, got '" + v + "'";
        return false;
      }
      a->tag_size = n[0];
    } else if (opt == "--threads") {
      if (!value(&v)) return false;
      char* end = nullptr;
      const long n = std::strtol(v.c_str(), &end, 10);
      if (v.empty() || *end != '\0' || n < 1 || n > kMaxThreads) {
        *error = "--threads takes 1.." + std::to_string(kMaxThreads) + ", got '" + v + "'";
        return false;
      }
      a->threads = static_cast<int>(n);
    } else if (opt == "--max-quads") {
      if (!value(&v)) return false;
      char* end = nullptr;
      const long n = std::strtol(v.c_str(), &end, 10);
      if (v.empty() || *end != '\0' || n < 0 || n > 1000000) {
        *error = "--max-quads takes 0..1000000, got '" + v + "'";
        return false;
      }
      a->max_quads = static_cast<int>(n);
    } else if (opt == "--symmetric-kirsch") {
      a->symmetric_kirsch = true;
    } else if (opt == "--threshold-cap") {
      if (!value(&v)) return false;
      std::vector<double> n;
      if (!parseNumberList(v, &n) || n.size() != 1 || !(n[0] >= 0 && n[0] <= 0.5)) {
        *error = "--threshold-cap takes a fraction 0..0.5, got '" + v + "'";
        return false;
      }
      a->threshold_cap_q8 = static_cast<int>(std::lround(n[0] * 256));
    } else if (opt == "--decimate") {
      if (!value(&v)) return false;
      char* end = nullptr;
      const long n = std::strtol(v.c_str(), &end, 10);
      if (v.empty() || *end != '\0' || n < 0 || n > 8) {
        *error = "--decimate takes 0 (auto) .. 8, got '" + v + "'";
        return false;
      }
      a->decimate = static_cast<int>(n);
    } else if (opt == "--max-hamming" || opt == "--repeat") {
      if (!value(&v)) return false;
      char* end = nullptr;
      const long n = std::strtol(v.c_str(), &end, 10);
      const bool hamming = opt == "--max-hamming";
      if (v.empty() || *end != '\0' || n < (hamming ? 0 : 1) || n > (hamming ? 3 : 100000)) {
        *error = opt + (hamming ? " takes 0..3" : " takes 1..100000") + ", got '" + v + "'";
        return false;
      }
      (hamming ? a->max_hamming : a->repeat) = static_cast<int>(n);
    } else if (!opt.empty() && opt[0] == '-' && opt != "-") {
      *error = "unknown option '" + opt + "' (try --help)";
      return false;
    } else {
      a->images.push_back(opt);
    }
  }
  if (a->families.empty()) a->families.push_back("tag36h11");
  return true;
}

// What a frame lost to a capacity (segments per direction, labels, max_quads), for a note on
// stderr: the tags there may be among it. Empty when nothing was lost.
std::string capacityNote(const DetectorCounters& c) {
  uint64_t overflow = 0, pixels = 0;
  for (int d = 0; d < kNumDirections; ++d) overflow += c.segment_overflow[d], pixels += c.dropped_pixels[d];
  std::string note;
  auto add = [&](const std::string& s) { note += (note.empty() ? "" : "; ") + s; };
  if (overflow > 0) add(std::to_string(overflow) + " segments beyond the segment capacity dropped");
  if (pixels > 0) add(std::to_string(pixels) + " pixels without a free label dropped");
  if (c.quads.dropped > 0) add(std::to_string(c.quads.dropped) + " quads beyond max_quads dropped (nested and three-side candidates go last)");
  return note;
}

// A JSON string literal (file names may hold anything).
std::string jsonString(const std::string& s) {
  std::string o = "\"";
  for (unsigned char c : s) {
    if (c == '"' || c == '\\') o += '\\', o += static_cast<char>(c);
    else if (c < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\u%04x", c);
      o += buf;
    } else o += static_cast<char>(c);
  }
  return o + "\"";
}

void printDetection(std::ostream& out, const Args& a, const std::string& file, const Detection& d,
                    const TagPose* pose) {
  char buf[512];
  // AprilTag 3's pixel convention: centres at +0.5.
  double c[8];
  for (int k = 0; k < 4; ++k) c[2 * k] = d.p[k].x + 0.5, c[2 * k + 1] = d.p[k].y + 0.5;
  std::array<double, 4> q{};
  if (pose) q = rotationToQuaternion(pose->R);
  if (a.json) {
    out << "{\"file\":" << jsonString(file) << ",\"family\":" << jsonString(d.family) << ",\"id\":" << d.id
        << ",\"hamming\":" << d.hamming;
    std::snprintf(buf, sizeof(buf), ",\"margin\":%.3f,\"corners\":[[%.3f,%.3f],[%.3f,%.3f],[%.3f,%.3f],[%.3f,%.3f]],\"centre\":[%.3f,%.3f]",
                  d.decision_margin, c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], d.c.x + 0.5, d.c.y + 0.5);
    out << buf;
    if (pose) {
      std::snprintf(buf, sizeof(buf), ",\"t\":[%.6f,%.6f,%.6f],\"q\":[%.6f,%.6f,%.6f,%.6f],\"reprojection_error\":%.4f,\"ambiguity\":%.4f",
                    pose->t[0], pose->t[1], pose->t[2], q[0], q[1], q[2], q[3], pose->reprojection_error, pose->ambiguity);
      out << buf;
    }
    out << "}\n";
    return;
  }
  std::snprintf(buf, sizeof(buf), "%s %d %d %.3f %.3f %.3f %.3f %.3f %.3f %.3f %.3f %.3f", file.c_str(), d.id, d.hamming,
                d.decision_margin, c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]);
  out << buf;
  if (pose) {
    std::snprintf(buf, sizeof(buf), " %.6f %.6f %.6f %.6f %.6f %.6f %.6f", pose->t[0], pose->t[1], pose->t[2], q[0], q[1],
                  q[2], q[3]);
    out << buf;
  }
  out << "\n";
}

// The image with each detection drawn: outline in green, corner 0 as a red dot (AprilTag 3's
// p[0], the tag's bottom-left when upright), family and id at the centre.
bool writeAnnotation(const std::string& dir, const std::string& file, const cv::Mat& px, PixelFormat format,
                     const std::vector<Detection>& dets, std::string* reason) {
  try {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    cv::Mat vis;
    if (format == PixelFormat::kMono8) cv::cvtColor(px, vis, cv::COLOR_GRAY2BGR);
    else vis = px.clone();
    const int thick = std::max(1, vis.cols / 600);
    for (const auto& d : dets) {
      std::vector<cv::Point> poly;
      for (const auto& p : d.p) poly.emplace_back(static_cast<int>(std::lround(p.x)), static_cast<int>(std::lround(p.y)));
      cv::polylines(vis, poly, true, cv::Scalar(0, 220, 0), thick, cv::LINE_AA);
      cv::circle(vis, poly[0], 2 * thick + 1, cv::Scalar(0, 0, 255), cv::FILLED, cv::LINE_AA);
      const std::string label = d.family + " " + std::to_string(d.id);
      const cv::Point at(static_cast<int>(d.c.x) - 4 * static_cast<int>(label.size()), static_cast<int>(d.c.y) + 4);
      cv::putText(vis, label, at, cv::FONT_HERSHEY_SIMPLEX, 0.35 * thick, cv::Scalar(0, 0, 0), 3 * thick, cv::LINE_AA);
      cv::putText(vis, label, at, cv::FONT_HERSHEY_SIMPLEX, 0.35 * thick, cv::Scalar(0, 255, 255), thick, cv::LINE_AA);
    }
    const std::string path = (std::filesystem::path(dir) / (std::filesystem::path(file).stem().string() + "_detections.png")).string();
    if (!cv::imwrite(path, vis)) {
      *reason = "cannot write " + path;
      return false;
    }
    return true;
  } catch (const cv::Exception& e) {
    *reason = std::string("cannot write the annotated picture: ") + e.what();
    return false;
  }
}

int run(int argc, char** argv, std::ostream& out, std::ostream& err) {
  Args a;
  std::string error;
  if (!parseArgs(argc, argv, &a, &error)) {
    err << kTool << ": " << error << "\n";
    return 2;
  }
  if (a.help) {
    printUsage(out);
    return 0;
  }
  if (a.images.empty()) {
    printUsage(err);
    return 2;
  }
  std::unique_ptr<Detector> ravven;
  std::unique_ptr<AprilTag3Detector> at3;
  Status st;
  if (a.backend == "ravven") {
    DetectorOptions o;
    o.families = a.families;
    o.decode.max_hamming = a.max_hamming;
    o.default_tag_size_m = a.tag_size;
    o.front_end.threads = o.quads.threads = a.threads;
    if (a.decimate >= 0) o.decimate = a.decimate;
    o.front_end.kirsch.symmetric = a.symmetric_kirsch;
    o.front_end.binarize.threshold_cap_q8 = static_cast<uint16_t>(a.threshold_cap_q8);
    if (a.max_quads >= 0) o.quads.max_quads = a.max_quads;
    st = Detector::create(o, &ravven);
  } else {
    AprilTag3Options o;
    o.families = a.families;
    o.max_hamming = a.max_hamming;
    o.nthreads = a.threads;
    if (a.decimate > 0) o.quad_decimate = a.decimate;
    st = AprilTag3Detector::create(o, &at3);
  }
  if (!st.ok()) {
    err << kTool << ": " << st.message << "\n";
    return 2;
  }
  const bool want_pose = a.has_camera && a.tag_size > 0;
  int frames = 0, failed = 0;
  std::size_t detections = 0;
  double total_ms = 0;
  ScopedOpenCvLogLevel quiet_opencv(cv::utils::logging::LOG_LEVEL_SILENT);
  for (const auto& file : a.images) {
    InputImage img;
    std::string reason;
    if (!loadImage(file, &img, &reason)) {
      err << kTool << ": " << file << ": " << reason << "\n";
      ++failed;
      continue;
    }
    const cv::Mat& px = img.pixels;
    const ImageView<const uint8_t> view(px.data, px.cols, px.rows, static_cast<std::ptrdiff_t>(px.step));
    cv::Mat gray;  // AprilTag 3 takes gray only
    if (at3) {
      if (img.format == PixelFormat::kMono8) gray = px;
      else cv::cvtColor(px, gray, cv::COLOR_BGR2GRAY);
    }
    std::vector<Detection> dets;
    std::vector<TagPose> poses;
    std::vector<Status> pose_status;
    std::string capacity_note;  // ravven's caps reached on this image (the first run's)
    bool ok = true;
    for (int rep = 0; rep < a.repeat && ok; ++rep) {
      const auto t0 = std::chrono::steady_clock::now();
      if (ravven) {
        DetectionResult r;
        st = ravven->detect(view, img.format, want_pose ? &a.camera : nullptr, &r);
        if (rep == 0 && st.ok()) capacity_note = capacityNote(r.counters);
        dets = std::move(r.detections);
        poses = std::move(r.poses);
        pose_status = std::move(r.pose_status);
      } else {
        // libapriltag has no upper size limit; the lower one is ours, for the same message.
        st = checkFrameSize(px.cols, px.rows, false);
        if (st.ok()) st = at3->detect(ImageView<const uint8_t>(gray.data, gray.cols, gray.rows, gray.step), &dets);
        if (st.ok() && want_pose) {
          poses.assign(dets.size(), TagPose());
          pose_status.assign(dets.size(), Status::Ok());
          for (std::size_t i = 0; i < dets.size(); ++i)
            pose_status[i] = estimateTagPose(dets[i], a.camera, a.tag_size, PoseOptions(), &poses[i]);
        }
      }
      total_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      ++frames;
      ok = st.ok();
    }
    if (!ok) {
      err << kTool << ": " << file << ": " << st.toString() << "\n";
      ++failed;
      continue;
    }
    if (!capacity_note.empty()) err << kTool << ": " << file << ": note: " << capacity_note << "\n";
    for (std::size_t i = 0; i < dets.size(); ++i) {
      const bool has_pose = want_pose && i < poses.size() && pose_status[i].ok();
      printDetection(out, a, file, dets[i], has_pose ? &poses[i] : nullptr);
    }
    if (!a.annotate_dir.empty() && !writeAnnotation(a.annotate_dir, file, px, img.format, dets, &reason)) {
      err << kTool << ": " << file << ": " << reason << "\n";
      ++failed;
    }
    detections += dets.size();
  }
  const double mean_ms = frames ? total_ms / frames : 0.0;
  char buf[160];
  if (a.json) {
    std::snprintf(buf, sizeof(buf), "{\"frames\":%d,\"detections\":%zu,\"mean_ms\":%.3f,\"backend\":\"%s\"}\n", frames,
                  detections, mean_ms, a.backend.c_str());
  } else {
    std::snprintf(buf, sizeof(buf), "# frames %d detections %zu mean_ms %.3f\n", frames, detections, mean_ms);
  }
  out << buf;
  return failed ? 1 : 0;
}

}  // namespace

int runDetectTool(int argc, char** argv, std::ostream& out, std::ostream& err) {
  try {
    return run(argc, argv, out, err);
  } catch (const std::exception& e) {
    err << kTool << ": internal error: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace tools
}  // namespace ravven_tag
