// scripts/realtime_exec, which pipeline.launch puts before its nodelet manager
// (realtime_priority:=P): the command runs with its own exit status; P = 0 leaves the scheduling
// alone; 1..99 gives SCHED_FIFO at P where the system allows it, else a warning and normal
// scheduling; anything else is refused with exit status 2 before the command runs.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace {

const std::string kScript = std::string(RAVVEN_SOURCE_DIR) + "/scripts/realtime_exec";

struct ScriptRun {
  int status = -1;
  std::string out;  // stdout and stderr
};

ScriptRun run(const std::string& args) {
  ScriptRun r;
  FILE* p = popen((kScript + " " + args + " 2>&1").c_str(), "r");
  if (p == nullptr) return r;
  std::array<char, 256> buf;
  while (std::fgets(buf.data(), buf.size(), p) != nullptr) r.out += buf.data();
  const int st = pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

bool fifoAllowed() { return std::system("chrt -f 5 true >/dev/null 2>&1") == 0; }

}  // namespace

TEST(RealtimeExec, PriorityZeroRunsTheCommandAsItIs) {
  const ScriptRun r = run("0 sh -c 'chrt -p $$; exit 7'");
  EXPECT_EQ(r.status, 7) << r.out;
  EXPECT_NE(r.out.find("SCHED_OTHER"), std::string::npos) << r.out;
}

TEST(RealtimeExec, BadPrioritiesAreRefusedBeforeTheCommandRuns) {
  for (const char* bad : {"abc", "-3", "100", "''"}) {
    const ScriptRun r = run(std::string(bad) + " sh -c 'echo ran'");
    EXPECT_EQ(r.status, 2) << bad << ": " << r.out;
    EXPECT_EQ(r.out.find("ran"), std::string::npos) << bad << ": " << r.out;
    EXPECT_NE(r.out.find("priority must be 0..99"), std::string::npos) << bad << ": " << r.out;
  }
}

TEST(RealtimeExec, FifoWhereAllowedElseAWarningAndNormalScheduling) {
  const ScriptRun r = run("5 sh -c 'chrt -p $$; exit 3'");
  EXPECT_EQ(r.status, 3) << r.out;  // the command ran either way
  if (fifoAllowed()) {
    EXPECT_NE(r.out.find("SCHED_FIFO"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("priority: 5"), std::string::npos) << r.out;
  } else {
    EXPECT_NE(r.out.find("refused"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("SCHED_OTHER"), std::string::npos) << r.out;
  }
}
