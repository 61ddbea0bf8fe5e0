// Row bands on a few threads: the one form of parallelism of the front end. Each stage of the
// thesis's pipeline is a 3x3 window or a per-pixel rule, so its rows are independent given its
// input; on a dual-core Cortex-A9 (the Zynq 7020) two bands halve a stage's latency, which is what
// a drone's control loop waits for.
//
// The helper threads come from one process-wide pool (src/parallel.cpp), started lazily and
// joined at exit. Why a pool: a stage takes 0.06-0.55 ms on a 752x480 frame, and starting and
// joining a std::thread per call (50-100 us, more under load) ate the gain of the second band.
// The pool keeps only idle threads between calls: no data, no per-caller state. Each call puts
// its bands up for grabs, runs the first band on the calling thread, then takes any band no
// helper has taken yet, and returns when every band has finished. So the stage functions stay
// reentrant: several Detectors (several nodelets in one manager) may call forBands at once, and
// forBands may be called from inside f; a call that finds every helper busy simply runs all its
// bands itself (it never waits for a band that has not started), so nothing can deadlock.
#pragma once

#include <algorithm>
#include <atomic>

namespace ravven_tag {

// Most threads a stage may use (a frame of 2048 rows still gets bands of 256 rows).
constexpr int kMaxThreads = 8;
// Most pieces forChunks splits its range into.
constexpr int kMaxChunks = 64;

namespace detail {
// One spin-wait step: the CPU's pause hint (x86 `pause`, ARM `yield`), which frees the core's
// shared resources to its sibling and saves power while a thread polls a flag.
inline void cpuRelax() {
#if (defined(__x86_64__) || defined(__i386__)) && (defined(__GNUC__) || defined(__clang__))
  __builtin_ia32_pause();
#elif defined(__aarch64__) || (defined(__arm__) && __ARM_ARCH >= 7)
  __asm__ __volatile__("yield" ::: "memory");
#else
  std::atomic_signal_fence(std::memory_order_seq_cst);
#endif
}

using BandFunction = void (*)(const void* context, int begin, int end);
void openWarmScope();
void closeWarmScope();
// Runs fn(context, begin, end) on `bands` (2..kMaxChunks) bands of [0, n) with the caller and at
// most `helpers` (1..bands - 1, at most kMaxThreads - 1) helper threads, see forBands.
void runBands(int n, int bands, int helpers, BandFunction fn, const void* context);
}  // namespace detail

// While one of these is alive (anywhere in the process), the pool's idle helper threads spin for
// the next job instead of going to sleep after a short spin: for a sequence of parallel steps
// with serial work between them (one frame of the detector), so that each step does not wait for
// a helper to wake up. Costs CPU: the helpers spin for as long as the scope is open. threads <= 1
// opens nothing.
class WarmHelpers {
 public:
  explicit WarmHelpers(int threads) : open_(threads > 1) {
    if (open_) detail::openWarmScope();
  }
  ~WarmHelpers() {
    if (open_) detail::closeWarmScope();
  }
  WarmHelpers(const WarmHelpers&) = delete;
  WarmHelpers& operator=(const WarmHelpers&) = delete;

 private:
  bool open_;
};

// Calls f(begin, end) for `chunks` consecutive pieces of [0, n) (chunk k is
// [n k / chunks, n (k + 1) / chunks)), the first on the calling thread, and returns when all are
// done. `threads` threads (the caller and threads - 1 helpers) draw the chunks one at a time as
// they come free: more chunks than threads suit work whose cost per index is uneven (a band of
// large quads next to a band of small ones), so that no thread idles while another has a long
// band left. Which thread runs which chunk is not fixed; threads is clamped to [1, min(n,
// kMaxThreads)] and chunks to [threads, min(n, kMaxChunks)]; threads <= 1 (or n < 2) is one plain
// call f(0, n). f must not throw; if it does anyway, the chunks already started still finish,
// those not yet started are skipped, and the first exception is rethrown on the calling thread
// (the pool stays usable).
template <typename F>
void forChunks(int n, int threads, int chunks, const F& f) {
  threads = std::clamp(threads, 1, std::min(kMaxThreads, std::max(1, n)));
  if (threads == 1) {
    f(0, n);
    return;
  }
  chunks = std::clamp(chunks, threads, std::max(threads, std::min(kMaxChunks, n)));
  detail::runBands(
      n, chunks, threads - 1,
      [](const void* context, int begin, int end) { (*static_cast<const F*>(context))(begin, end); }, &f);
}

// One band per thread: f(begin, end) for `threads` consecutive bands covering [0, n), band t
// [n t / threads, n (t + 1) / threads) (forChunks with as many chunks as threads).
template <typename F>
void forBands(int n, int threads, const F& f) {
  forChunks(n, threads, std::min(threads, kMaxThreads), f);
}

}  // namespace ravven_tag
