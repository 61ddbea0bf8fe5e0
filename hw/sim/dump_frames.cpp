// Writes the frames the RTL testbench reads beside its own: a slice of the flight bag's frames
// (the simulated flight of docs/flight_bag.md, rendered as make_flight_bag renders them) around
// its busiest frame, and frames of the synthetic set (the benchmark's scenes), as PGM files.
//
// dump_frames OUT_DIR FLIGHT_FRAMES SYNTH_FRAMES
//   OUT_DIR/flight/NNNN.pgm  FLIGHT_FRAMES consecutive flight frames, the busiest (most tags with
//                            all corners in view, scanned every 15th frame) among them
//   OUT_DIR/synth_NNN.pgm    the first SYNTH_FRAMES frames of the synthetic set (seed 1)
#include <sys/stat.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "ros_tools/flight_scenario.h"
#include "ravven_tag/sim/dataset.h"

using namespace ravven_tag;

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: dump_frames OUT_DIR FLIGHT_FRAMES SYNTH_FRAMES\n");
    return 2;
  }
  const std::string out = argv[1];
  const int n_flight = std::atoi(argv[2]);
  const int n_synth = std::atoi(argv[3]);
  ::mkdir(out.c_str(), 0755);
  ::mkdir((out + "/flight").c_str(), 0755);
  flight::FlightSpec spec;
  const int total = flight::frameCount(spec);
  int best = 0, best_tags = -1;
  cv::Mat img;
  flight::FrameTruth truth;
  for (int i = 0; i < total && n_flight > 0; i += 15) {
    if (!flight::renderFrame(spec, i, &img, &truth).ok()) continue;
    if (static_cast<int>(truth.visible_ids.size()) > best_tags) {
      best_tags = static_cast<int>(truth.visible_ids.size());
      best = i;
    }
  }
  const int first = std::max(0, std::min(total - n_flight, best - n_flight / 2));
  int most = 0;
  for (int i = first; i < first + n_flight && i < total; ++i) {
    const Status st = flight::renderFrame(spec, i, &img, &truth);
    if (!st.ok()) { std::fprintf(stderr, "flight frame %d: %s\n", i, st.toString().c_str()); return 1; }
    most = std::max(most, static_cast<int>(truth.visible_ids.size()));
    char name[64];
    std::snprintf(name, sizeof(name), "/flight/%04d.pgm", i);
    cv::imwrite(out + name, img);
  }
  std::printf("dump_frames: flight frames %d .. %d (up to %d tags in view), ", first, first + n_flight - 1, most);
  sim::DatasetSpec ds;
  ds.frames_per_bin = 1;
  ds.distractors_per_kind = 1;
  const std::vector<sim::DatasetFrame> set = sim::makeSyntheticSet(ds);
  int written = 0;
  for (std::size_t k = 0; k < set.size() && written < n_synth; ++k) {
    sim::RenderedScene r;
    if (!sim::renderFrame(set[k], &r).ok()) continue;
    char name[64];
    std::snprintf(name, sizeof(name), "/synth_%03d.pgm", written);
    cv::imwrite(out + name, r.image);
    ++written;
  }
  std::printf("%d synthetic frames\n", written);
  return 0;
}
