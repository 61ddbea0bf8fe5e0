// Helpers shared by the rostest gtest nodes in test/ros/: bounded waits and diagnostic lookups.
#pragma once

#include <string>

#include <diagnostic_msgs/DiagnosticStatus.h>
#include <ros/ros.h>

namespace ravven_tag {
namespace rostest_util {

// Spins until `done()` or the timeout (wall time); false on timeout. Never an unbounded sleep.
template <typename F>
bool waitFor(F done, double timeout_s) {
  const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(timeout_s);
  while (ros::ok() && ros::WallTime::now() < end) {
    ros::spinOnce();
    if (done()) return true;
    ros::WallDuration(0.005).sleep();
  }
  ros::spinOnce();
  return done();
}

// The value of `key` in a diagnostic status, "" when absent.
inline std::string diagnosticValue(const diagnostic_msgs::DiagnosticStatus& s, const std::string& key) {
  for (const auto& kv : s.values)
    if (kv.key == key) return kv.value;
  return "";
}

}  // namespace rostest_util
}  // namespace ravven_tag
