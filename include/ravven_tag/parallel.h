// Row bands on a few threads: the one form of parallelism of the front end. Each stage of the
// thesis's pipeline is a 3x3 window or a per-pixel rule, so its rows are independent given its
// input; on a dual-core Cortex-A9 (the Zynq 7020) two bands halve a stage's latency, which is what
// a drone's control loop waits for. Threads are started and joined inside one call: nothing
// persists between calls, so every stage function stays reentrant.
#pragma once

#include <algorithm>
#include <thread>
#include <vector>

namespace ravven_tag {

// Most threads a stage may use (a frame of 2048 rows still gets bands of 256 rows).
constexpr int kMaxThreads = 8;

// Calls f(begin, end) for `threads` consecutive bands covering [0, n), the first band on the
// calling thread, and returns when all are done. threads <= 1 (or n < 2) is one plain call.
template <typename F>
void forBands(int n, int threads, const F& f) {
  threads = std::clamp(threads, 1, std::min(kMaxThreads, std::max(1, n)));
  if (threads == 1) {
    f(0, n);
    return;
  }
  std::vector<std::thread> workers;
  workers.reserve(static_cast<std::size_t>(threads - 1));
  for (int t = 1; t < threads; ++t) {
    const int begin = static_cast<int>(static_cast<long long>(n) * t / threads);
    const int end = static_cast<int>(static_cast<long long>(n) * (t + 1) / threads);
    workers.emplace_back([&f, begin, end] { f(begin, end); });
  }
  f(0, static_cast<int>(static_cast<long long>(n) / threads));
  for (std::thread& w : workers) w.join();
}

}  // namespace ravven_tag
