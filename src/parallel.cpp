// The helper pool behind forBands (parallel.h).
//
// One process-wide pool of at most kMaxThreads - 1 workers, started as demand needs them (a
// process that only ever asks for 2 bands gets one worker). A call is a Job on the caller's
// stack: an atomic "next band" counter that the caller and any helper draw from, and a count of
// attached helpers that the caller waits to fall to zero before it returns (or rethrows). The
// caller draws bands itself until none are left, so it never waits for a band that no one has
// started: a call whose helpers are all busy (other callers, nested calls) just runs every band
// itself, which is what makes concurrent and nested callers deadlock-free.
//
// Latency: a worker that finishes a job spins briefly for the next one (the stages of a frame
// follow each other within microseconds) before it sleeps on the condition variable, and a
// caller waiting for its last helper spins briefly before it sleeps too (on a 2-core EPYC, this
// took the two-thread front end from about 1.05-1.10 to 0.95-1.0 ms per 752x480 frame). While a
// WarmHelpers scope is open (a Detector's frame) idle workers spin on until it closes: the back
// end's jobs are 50-200 us apart (serial steps between them), longer than the short spin, and
// waking a sleeping worker took 30-80 us on the EPYC VM, a quarter of a small job.
//
// Exceptions (f must not throw; if it does): a band's exception is caught where it ran, the
// bands not yet started are skipped, and the caller rethrows the first one after every helper
// has left its job, so neither the pool nor the caller's stack frame is left half-used.
//
// Exit: the pool is a function-local static; its destructor stops and joins the workers. A
// trivially destructible flag marks it gone, so a forBands from a later static destructor runs
// its bands on the calling thread instead of touching the destroyed pool.
#include "ravven_tag/parallel.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <new>
#include <system_error>
#include <thread>
#include <vector>

#if defined(__linux__)
#include <sched.h>
#endif

namespace ravven_tag {
namespace detail {
namespace {

// How long an idle worker spins for the next job, and a caller for its helpers, before sleeping.
// 250 us is meant to cover the gap between two stages of the nodelet chain (their ROS messages
// between them); it was 50 us (bag_bench, 3 rounds each: the fused p99 4.90 / 4.76 / 6.08 ms
// against 5.65 / 5.39 / 4.97 before; the chain's moved within its noise).
constexpr std::chrono::microseconds kWorkerSpin{250};
constexpr std::chrono::microseconds kCallerSpin{100};
// How often a helper spinning in a WarmHelpers scope yields the CPU.
constexpr std::chrono::microseconds kWarmYield{10};

// The CPU the calling thread runs on, -1 where unknown.
inline int currentCpu() {
#if defined(__linux__)
  return sched_getcpu();
#else
  return -1;
#endif
}

// A helper woken onto its caller's CPU shares that CPU with it, and its band runs after the
// caller's instead of beside it. Linux does this to a thread woken after a few milliseconds
// asleep (the wake-affine placement: measured on the 2-vCPU EPYC VM, a helper woken after 14 ms
// landed on its caller's CPU in 66 of 74 jobs, and four 250 us stages took 2.0 ms instead of
// 1.1 ms; a node at a camera's frame rate sleeps that long between frames). So a helper that
// finds itself there narrows its affinity to the CPUs it started with less the caller's, which
// moves it at once; on the next such job it widens again around the new caller CPU. Nothing
// happens while the caller and the helpers run on different CPUs (one sched_getcpu per job).
class CpuAvoider {
 public:
  CpuAvoider() {
#if defined(__linux__)
    CPU_ZERO(&allowed_);
    ok_ = sched_getaffinity(0, sizeof(allowed_), &allowed_) == 0 && CPU_COUNT(&allowed_) > 1;
#endif
  }
  void avoid(int caller_cpu) {
#if defined(__linux__)
    if (!ok_ || caller_cpu < 0 || caller_cpu >= CPU_SETSIZE || currentCpu() != caller_cpu) return;
    if (!CPU_ISSET(caller_cpu, &allowed_)) return;
    cpu_set_t set = allowed_;
    CPU_CLR(caller_cpu, &set);
    sched_setaffinity(0, sizeof(set), &set);  // a failure only leaves the placement as it was
#else
    (void)caller_cpu;
#endif
  }

 private:
#if defined(__linux__)
  cpu_set_t allowed_;
  bool ok_ = false;
#endif
};

// Spins until done() or the time is up; returns done().
template <typename Done>
bool spinUntil(std::chrono::microseconds limit, const Done& done) {
  if (done()) return true;
  const auto deadline = std::chrono::steady_clock::now() + limit;
  for (unsigned i = 1;; ++i) {
    cpuRelax();
    if (done()) return true;
    if ((i & 31) == 0 && std::chrono::steady_clock::now() >= deadline) return false;
  }
}

struct Job {
  Job(int n_, int bands_, int helpers_, BandFunction fn_, const void* context_)
      : fn(fn_), context(context_), n(n_), bands(bands_), helpers(helpers_) {}

  // Band b of [0, n).
  void runBand(int b) {
    if (failed.load(std::memory_order_relaxed)) return;  // an earlier band threw: skip the rest
    const int begin = static_cast<int>(static_cast<long long>(n) * b / bands);
    const int end = static_cast<int>(static_cast<long long>(n) * (b + 1) / bands);
    try {
      fn(context, begin, end);
    } catch (...) {
      std::lock_guard<std::mutex> lock(done_mutex);
      if (!error) error = std::current_exception();
      failed.store(true, std::memory_order_relaxed);
    }
  }
  // Draws and runs bands until none is left.
  void drain() {
    for (int b; (b = next.fetch_add(1, std::memory_order_relaxed)) < bands;) runBand(b);
  }
  // A helper's last touch of the job: after it, the caller may return and the Job is gone.
  void detachHelper() {
    std::lock_guard<std::mutex> lock(done_mutex);
    if (active.fetch_sub(1, std::memory_order_acq_rel) == 1) done_cv.notify_one();
  }
  // The caller: waits until no helper is attached (none can attach any more, see retract).
  void waitForHelpers() {
    spinUntil(kCallerSpin, [this] { return active.load(std::memory_order_acquire) == 0; });
    // Always take the mutex, even when the spin saw zero: the last helper may still be inside
    // detachHelper (notifying), and the mutex and condition variable die with this Job.
    std::unique_lock<std::mutex> lock(done_mutex);
    done_cv.wait(lock, [this] { return active.load(std::memory_order_acquire) == 0; });
  }

  const BandFunction fn;
  const void* const context;
  const int n, bands;
  const int helpers;          // most helpers wanted (1 .. bands - 1)
  std::atomic<int> next{1};  // band 0 is the caller's
  std::atomic<bool> failed{false};
  std::atomic<int> active{0};  // helpers attached: +1 under the pool's mutex, -1 in detachHelper
  int caller_cpu = -1;         // where the caller ran when it posted the job
  int slots = 0;               // helpers still wanted (guarded by the pool's mutex)
  bool queued = false;         // in the pool's queue (guarded by the pool's mutex)
  std::mutex done_mutex;
  std::condition_variable done_cv;
  std::exception_ptr error;  // first exception of a band (guarded by done_mutex)
};

// Open WarmHelpers scopes in the process, and the CPU the first of them was opened on.
std::atomic<int> g_warm_scopes{0};
std::atomic<int> g_warm_cpu{-1};

// Set by ~Pool; trivially destructible, so it can be read after the pool is destroyed.
std::atomic<bool> g_pool_gone{false};

class Pool {
 public:
  static Pool* instance() {
    if (g_pool_gone.load(std::memory_order_acquire)) return nullptr;
    static Pool pool;
    return &pool;
  }

  Pool() { queue_.reserve(4 * kMaxThreads); }

  ~Pool() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
      g_pool_gone.store(true, std::memory_order_release);
    }
    wake_.notify_all();
    for (std::thread& t : workers_) t.join();
  }

  Pool(const Pool&) = delete;
  Pool& operator=(const Pool&) = delete;

  // Offers the job's bands 1.. to the workers; false if the pool is stopping.
  bool post(Job* job) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_) return false;
    try {
      queue_.push_back(job);  // (room for 4 kMaxThreads jobs is reserved: this rarely allocates)
    } catch (const std::bad_alloc&) {
      return false;  // the caller runs every band itself
    }
    job->slots = job->helpers;
    job->queued = true;
    queued_.store(static_cast<int>(queue_.size()), std::memory_order_release);
    int open = 0;
    for (const Job* j : queue_) open += j->slots;
    // Start workers while the open slots outnumber the idle workers, up to the cap: no more than
    // the widest job has asked for. A thread that cannot be started is no error: the caller runs
    // the band itself.
    widest_ = std::max(widest_, job->helpers);
    while (available_ < open && static_cast<int>(workers_.size()) < std::min(kMaxThreads - 1, widest_)) {
      try {
        workers_.emplace_back(&Pool::workerLoop, this);
      } catch (const std::system_error&) {
        break;
      }
      ++available_;
    }
    for (int i = 0; i < std::min(job->slots, sleeping_); ++i) wake_.notify_one();
    return true;
  }

  // A WarmHelpers scope opened: sleeping workers get up and spin (so that the frame's first
  // parallel step does not wait for them to wake).
  void wakeForScope(int cpu) {
    std::lock_guard<std::mutex> lock(mutex_);
    g_warm_cpu.store(cpu, std::memory_order_relaxed);
    if (sleeping_ > 0) wake_.notify_all();
  }

  // Takes the job off the queue: after this no helper can attach to it.
  void retract(Job* job) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!job->queued) return;
    queue_.erase(std::find(queue_.begin(), queue_.end(), job));
    job->queued = false;
    queued_.store(static_cast<int>(queue_.size()), std::memory_order_release);
  }

 private:
  void workerLoop() {
    CpuAvoider cpus;
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      if (stop_) return;
      if (queue_.empty()) {
        lock.unlock();
        // Spin for the next job: kWorkerSpin, and on while a WarmHelpers scope is open, yielding
        // the CPU every kWarmYield: a caller woken onto this CPU (wake-affine placement again,
        // e.g. after it blocked for its helpers) would otherwise wait out a scheduler time slice
        // of this spin (3-6 ms stalls of one stage, measured) before it could post the next job.
        const auto job_queued = [this] { return queued_.load(std::memory_order_relaxed) > 0; };
        const auto warm = [] { return g_warm_scopes.load(std::memory_order_relaxed) > 0; };
        while (!spinUntil(kWorkerSpin, job_queued) && warm()) {
          while (warm() && !spinUntil(kWarmYield, job_queued)) std::this_thread::yield();
        }
        lock.lock();
        if (queue_.empty() && !stop_) {
          ++sleeping_;
          wake_.wait(lock, [this, &warm] { return stop_ || !queue_.empty() || warm(); });
          --sleeping_;
          if (queue_.empty() && !stop_) {  // woken by a WarmHelpers scope: off its CPU, then spin
            const int cpu = g_warm_cpu.load(std::memory_order_relaxed);
            lock.unlock();
            cpus.avoid(cpu);
            lock.lock();
          }
        }
        continue;
      }
      Job* job = queue_.front();  // oldest first
      job->active.fetch_add(1, std::memory_order_relaxed);
      if (--job->slots == 0) {
        queue_.erase(queue_.begin());
        job->queued = false;
        queued_.store(static_cast<int>(queue_.size()), std::memory_order_release);
      }
      --available_;
      const int caller_cpu = job->caller_cpu;
      lock.unlock();
      cpus.avoid(caller_cpu);
      job->drain();
      // Idle again before the caller can see its job done: its next post (often microseconds
      // later, the next stage) then counts this worker as available instead of starting another
      // one. Lock order pool -> job, as everywhere (nobody takes the pool's mutex while holding
      // a job's).
      lock.lock();
      ++available_;
      job->detachHelper();
    }
  }

  std::mutex mutex_;
  std::condition_variable wake_;
  std::vector<Job*> queue_;      // jobs with helper slots open, oldest first
  std::atomic<int> queued_{0};   // queue_.size(), for spinning workers
  std::vector<std::thread> workers_;
  int available_ = 0;  // workers not attached to a job
  int widest_ = 0;     // most helpers one job has asked for
  int sleeping_ = 0;   // workers waiting on wake_
  bool stop_ = false;
};

}  // namespace

void openWarmScope() {
  if (g_warm_scopes.fetch_add(1, std::memory_order_relaxed) == 0) {
    Pool* pool = Pool::instance();
    if (pool != nullptr) pool->wakeForScope(currentCpu());
  }
}
void closeWarmScope() { g_warm_scopes.fetch_sub(1, std::memory_order_relaxed); }

void runBands(int n, int bands, int helpers, BandFunction fn, const void* context) {
  Job job(n, bands, std::min(bands - 1, std::max(1, helpers)), fn, context);
  job.caller_cpu = currentCpu();
  Pool* pool = Pool::instance();
  const bool posted = pool != nullptr && pool->post(&job);
  job.runBand(0);
  job.drain();
  if (posted) {
    pool->retract(&job);
    job.waitForHelpers();
  }
  if (job.error) std::rethrow_exception(job.error);
}

}  // namespace detail
}  // namespace ravven_tag
