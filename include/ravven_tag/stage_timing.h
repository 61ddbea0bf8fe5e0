// Per-stage wall time, stamped after each stage (as AprilTag's timeprofile), shared by the front
// end and the fused detector so that both report one table in pipeline order.
#pragma once

#include <chrono>
#include <vector>

namespace ravven_tag {

struct StageTiming {
  const char* stage;  // one of the kStage* names
  double ms;          // wall time of the stage on this frame
};

// Appends one StageTiming per stamp() to `out`: the time since construction or the last stamp.
class StageClock {
 public:
  explicit StageClock(std::vector<StageTiming>* out) : out_(out), last_(Clock::now()) {}
  void stamp(const char* stage) {
    const auto now = Clock::now();
    out_->push_back({stage, std::chrono::duration<double, std::milli>(now - last_).count()});
    last_ = now;
  }

 private:
  using Clock = std::chrono::steady_clock;
  std::vector<StageTiming>* out_;
  Clock::time_point last_;
};

inline double totalMs(const std::vector<StageTiming>& timings) {
  double t = 0;
  for (const auto& s : timings) t += s.ms;
  return t;
}

}  // namespace ravven_tag
