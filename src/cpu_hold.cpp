// CpuHold (cpu_hold.h): PM QoS request and SCHED_IDLE spinners.
#include "ravven_tag/cpu_hold.h"

#include <atomic>
#include <chrono>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <string>
#include <system_error>

#include "ravven_tag/parallel.h"

#if defined(__linux__)
#include <fcntl.h>
#include <pthread.h>
#include <sched.h>
#include <time.h>
#include <unistd.h>
#endif

namespace ravven_tag {

struct CpuHold::Shared {
  std::atomic<bool> stop{false};
  std::vector<int> start_error;      // per spinner: 0, or the errno of its set-up
  std::vector<std::atomic<bool>> started;
#if defined(__linux__)
  std::vector<clockid_t> clocks;     // per spinner, valid while it runs
#endif
  explicit Shared(std::size_t n) : start_error(n, 0), started(n) {
#if defined(__linux__)
    clocks.resize(n);
#endif
  }
};

#if defined(__linux__)

namespace {

double clockSeconds(clockid_t id) {
  timespec ts{};
  if (clock_gettime(id, &ts) != 0) return 0.0;
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

// The spinner's loop: pause hints, and a sched_yield every 10 us, so that a normal thread that
// yields its CPU while it polls (a pool helper waiting for work) gets it back within that instead
// of at the spinner's next preemption.
void spin(const std::atomic<bool>& stop) {
  constexpr std::chrono::microseconds kYield{10};
  auto next = std::chrono::steady_clock::now() + kYield;
  while (!stop.load(std::memory_order_relaxed)) {
    for (int i = 0; i < 32; ++i) detail::cpuRelax();
    const auto now = std::chrono::steady_clock::now();
    if (now >= next) {
      sched_yield();
      next = now + kYield;
    }
  }
}

}  // namespace

Status CpuHold::start(const CpuHoldOptions& options) {
  stop();
  stopped_cpu_s_ = 0.0;
  if (options.pm_qos) {
    // The request holds while the file is open; 0: no wake-up latency accepted.
    const int fd = ::open("/dev/cpu_dma_latency", O_WRONLY | O_CLOEXEC);
    if (fd >= 0) {
      const int32_t zero = 0;
      if (::write(fd, &zero, sizeof(zero)) == static_cast<ssize_t>(sizeof(zero)))
        pm_qos_fd_ = fd;
      else
        ::close(fd);
    }
  }
  if (!options.spin) return Status::Ok();

  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  if (sched_getaffinity(0, sizeof(allowed), &allowed) != 0) {
    const std::string why = std::strerror(errno);
    stop();
    return Status::Error(StatusCode::kIoError, "cpu hold: sched_getaffinity failed (" + why + ")");
  }
  for (int c = 0; c < CPU_SETSIZE; ++c)
    if (CPU_ISSET(c, &allowed)) cpus_.push_back(c);
  shared_ = std::make_shared<Shared>(cpus_.size());
  for (std::size_t i = 0; i < cpus_.size(); ++i) {
    try {
      threads_.emplace_back([shared = shared_, i, cpu = cpus_[i]] {
        cpu_set_t one;
        CPU_ZERO(&one);
        CPU_SET(cpu, &one);
        int err = pthread_setaffinity_np(pthread_self(), sizeof(one), &one);
        if (err == 0) {
          sched_param sp{};
          sp.sched_priority = 0;
          err = pthread_setschedparam(pthread_self(), SCHED_IDLE, &sp);
        }
        if (err == 0) err = pthread_getcpuclockid(pthread_self(), &shared->clocks[i]);
        shared->start_error[i] = err;
        shared->started[i].store(true);
        if (err == 0) spin(shared->stop);
      });
    } catch (const std::system_error& e) {
      // No thread for this CPU nor for those after it: each counts as a failed start.
      for (std::size_t j = i; j < cpus_.size(); ++j) {
        shared_->start_error[j] = e.code().value() != 0 ? e.code().value() : EAGAIN;
        shared_->started[j].store(true);
      }
      break;
    }
  }
  for (std::size_t i = 0; i < cpus_.size(); ++i)
    while (!shared_->started[i].load()) std::this_thread::yield();
  for (std::size_t i = 0; i < cpus_.size(); ++i) {
    if (shared_->start_error[i] != 0) {
      const std::string why = std::strerror(shared_->start_error[i]);
      const std::string cpu = std::to_string(cpus_[i]);
      stop();
      return Status::Error(StatusCode::kIoError, "cpu hold: the spinner for CPU " + cpu +
                                                     " could not be pinned and set to SCHED_IDLE (" + why + ")");
    }
  }
  return Status::Ok();
}

void CpuHold::stop() {
  if (!threads_.empty()) {
    // The spinners' CPU time, read while their clocks are still valid (what they spin between
    // this and their exit is a few microseconds).
    stopped_cpu_s_ = cpuSeconds();
    shared_->stop.store(true);
    for (std::thread& t : threads_) t.join();
  }
  threads_.clear();
  cpus_.clear();
  shared_.reset();
  if (pm_qos_fd_ >= 0) ::close(pm_qos_fd_);
  pm_qos_fd_ = -1;
}

double CpuHold::cpuSeconds() const {
  if (threads_.empty()) return stopped_cpu_s_;  // the last hold's, until the next start()
  double s = 0.0;
  for (std::size_t i = 0; i < threads_.size(); ++i)
    if (shared_->start_error[i] == 0) s += clockSeconds(shared_->clocks[i]);
  return s;
}

#else  // not Linux

Status CpuHold::start(const CpuHoldOptions&) {
  return Status::Error(StatusCode::kInvalidArgument, "cpu hold: only on Linux");
}
void CpuHold::stop() {}
double CpuHold::cpuSeconds() const { return 0.0; }

#endif

}  // namespace ravven_tag
