// Keeping the CPUs from going idle while a latency-bound pipeline runs.
//
// Why: a CPU with nothing to run halts, and waking it again is not free. On bare-metal x86 a
// deep C-state takes tens to hundreds of microseconds to leave; in a virtual machine a halted
// virtual CPU gives its host core away, and when the next camera frame or a helper's job needs it
// the hypervisor must schedule it again, which on a busy host takes milliseconds. Measured on the
// 2-core development VM (cyclictest-like SCHED_FIFO threads woken every 1 ms, 15 s): 10-240
// wake-ups over 1 ms late with the CPUs otherwise idle, 2 with every CPU kept busy at the lowest
// priority; in the flight bag's benchmark the frames a stall met fell from 4-38 to 0-4 a pass.
//
// What it does while held:
//  - asks the kernel for a CPU wake-up latency of 0 (PM QoS, /dev/cpu_dma_latency, held open as
//    cyclictest and tuned's latency-performance profile do): the idle governor then stays out of
//    deep C-states. Needs root; where refused it is skipped (latencyRequestHeld() says which).
//  - runs one spinner per CPU of the process's affinity mask, pinned, under SCHED_IDLE: it only
//    ever runs when the CPU has nothing else to run, any other thread (normal or real-time)
//    preempts it on wake-up, and it yields every few microseconds. So the CPU is never idle,
//    which covers what PM QoS does not: a VM (or any kernel) without a cpuidle driver, where an
//    idle CPU halts whatever is asked.
//
// The price is power: every CPU shows 100% busy, the spinners' time (cpuSeconds()) being the idle
// time. A battery-powered drone on a bare-metal Zynq does not need it (its idle CPUs wake in
// microseconds); use it where the benchmark or the flight computer is a VM or a deep-sleeping
// x86. pipeline.launch hold_cpus:=true (the ravven_tag/CpuHold nodelet), bag_bench --hold-cpus.
//
// Linux only; elsewhere start() returns an error. Not copyable; stop() (or the destructor) joins.
// One owner calls it (start, stop and cpuSeconds are not meant to race with each other).
#pragma once

#include <memory>
#include <thread>
#include <vector>

#include "ravven_tag/status.h"

namespace ravven_tag {

struct CpuHoldOptions {
  bool spin = true;         // the SCHED_IDLE spinners
  bool pm_qos = true;       // the /dev/cpu_dma_latency request (0 us)
};

class CpuHold {
 public:
  CpuHold() = default;
  ~CpuHold() { stop(); }
  CpuHold(const CpuHold&) = delete;
  CpuHold& operator=(const CpuHold&) = delete;

  // Starts holding (stops an earlier hold first). An error when a spinner could not be started
  // or given SCHED_IDLE (then nothing is held); a refused PM QoS request is not an error.
  Status start(const CpuHoldOptions& options = CpuHoldOptions());
  // Stops the spinners and drops the PM QoS request; a no-op when not holding.
  void stop();

  bool running() const { return !threads_.empty() || pm_qos_fd_ >= 0; }
  // Spinner threads running (one per CPU the process may use).
  int spinners() const { return static_cast<int>(threads_.size()); }
  // The CPUs they are pinned to, in order.
  const std::vector<int>& cpus() const { return cpus_; }
  bool latencyRequestHeld() const { return pm_qos_fd_ >= 0; }
  // CPU seconds the spinners have used since start() (read while running, or up to stop()).
  double cpuSeconds() const;

 private:
  struct Shared;
  std::shared_ptr<Shared> shared_;
  std::vector<std::thread> threads_;
  std::vector<int> cpus_;
  int pm_qos_fd_ = -1;
  double stopped_cpu_s_ = 0.0;  // cpuSeconds() of the last hold, taken by stop()
};

}  // namespace ravven_tag
