// CpuHold (cpu_hold.h): one SCHED_IDLE spinner pinned to each CPU of the process, its CPU time
// reported, normal threads still served, stop() joining, restart and double stop harmless.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <set>
#include <thread>
#include <vector>

#include <sched.h>

#include "ravven_tag/cpu_hold.h"
#include "ravven_tag/parallel.h"
#include "support/thread_policy.h"

using namespace ravven_tag;

namespace {

int allowedCpus() {
  cpu_set_t s;
  CPU_ZERO(&s);
  if (sched_getaffinity(0, sizeof(s), &s) != 0) return 0;
  return CPU_COUNT(&s);
}

int idlePolicyThreads() { return testing_support::threadsWithPolicy(SCHED_IDLE); }

}  // namespace

TEST(CpuHold, OneIdlePolicySpinnerPerAllowedCpu) {
  const int cpus = allowedCpus();
  ASSERT_GT(cpus, 0);
  const int before = idlePolicyThreads();
  CpuHold hold;
  const Status st = hold.start();
  ASSERT_TRUE(st.ok()) << st.toString();
  EXPECT_TRUE(hold.running());
  EXPECT_EQ(hold.spinners(), cpus);
  const std::set<int> distinct(hold.cpus().begin(), hold.cpus().end());
  EXPECT_EQ(static_cast<int>(distinct.size()), cpus);
  EXPECT_EQ(idlePolicyThreads() - before, cpus);
  hold.stop();
  EXPECT_FALSE(hold.running());
  EXPECT_EQ(hold.spinners(), 0);
  // Joined threads leave /proc/self/task at once natively; under qemu-user (the armhf tests) the
  // emulator's host thread lingers for a moment after the join, so allow it up to 2 s.
  for (int i = 0; i < 200 && idlePolicyThreads() != before; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(idlePolicyThreads(), before);
}

TEST(CpuHold, SpinnersUseTheIdleTimeAndReportIt) {
  CpuHold hold;
  ASSERT_TRUE(hold.start().ok());
  // The spinners accumulate CPU time while this thread sleeps (the CPUs are otherwise idle).
  double cpu = 0.0;
  for (int i = 0; i < 200 && cpu <= 0.0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    cpu = hold.cpuSeconds();
  }
  EXPECT_GT(cpu, 0.0);
  hold.stop();
  const double after = hold.cpuSeconds();
  EXPECT_GE(after, cpu);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(hold.cpuSeconds(), after) << "stopped spinners gained CPU time";
}

TEST(CpuHold, NormalThreadsAndThePoolStillRun) {
  CpuHold hold;
  ASSERT_TRUE(hold.start().ok());
  // A normal thread per CPU and a parallel job both finish with the right result while every
  // CPU has a spinner (which yields to them).
  std::vector<std::thread> workers;
  std::atomic<uint64_t> total{0};
  const int cpus = allowedCpus();
  for (int t = 0; t < cpus; ++t)
    workers.emplace_back([&] {
      uint64_t s = 0;
      for (uint64_t i = 0; i < 20000000; ++i) s += i & 7;
      total += s;
    });
  for (std::thread& w : workers) w.join();
  EXPECT_EQ(total.load(), uint64_t(cpus) * (20000000ull / 8) * 28);
  std::atomic<int64_t> sum{0};
  for (int rep = 0; rep < 50; ++rep)
    forChunks(1000, 2, 8, [&](int b, int e) {
      int64_t s = 0;
      for (int i = b; i < e; ++i) s += i;
      sum += s;
    });
  EXPECT_EQ(sum.load(), int64_t(50) * 999 * 1000 / 2);
}

TEST(CpuHold, RestartAndRepeatedStopAreHarmless) {
  CpuHold hold;
  hold.stop();  // never started
  ASSERT_TRUE(hold.start().ok());
  ASSERT_TRUE(hold.start().ok());  // restarts: still one spinner per CPU
  EXPECT_EQ(hold.spinners(), allowedCpus());
  hold.stop();
  hold.stop();
  EXPECT_FALSE(hold.running());
}

TEST(CpuHold, WithoutSpinnersOnlyTheLatencyRequestIsHeld) {
  CpuHold hold;
  CpuHoldOptions o;
  o.spin = false;
  ASSERT_TRUE(hold.start(o).ok());
  EXPECT_EQ(hold.spinners(), 0);
  // Root may open /dev/cpu_dma_latency, others may not: either way running() says whether
  // anything is held.
  EXPECT_EQ(hold.running(), hold.latencyRequestHeld());
  o.pm_qos = false;
  ASSERT_TRUE(hold.start(o).ok());
  EXPECT_FALSE(hold.running());
  EXPECT_FALSE(hold.latencyRequestHeld());
}
