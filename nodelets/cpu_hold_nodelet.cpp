// ravven_tag/CpuHold: keeps every CPU of the nodelet manager's process from going idle while it is
// loaded (ravven_tag::CpuHold, cpu_hold.h; pipeline.launch hold_cpus:=true). No topics. Parameters:
// ~spin (true: one SCHED_IDLE spinner per CPU) and ~pm_qos (true: a 0 us request on
// /dev/cpu_dma_latency where it may be written). A spinner that cannot start is an error in the
// log, and the manager runs on without the hold.
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>

#include "ravven_tag/cpu_hold.h"

namespace ravven_tag {

class CpuHoldNodelet : public nodelet::Nodelet {
 private:
  void onInit() override {
    ros::NodeHandle& pnh = getPrivateNodeHandle();
    CpuHoldOptions o;
    o.spin = pnh.param("spin", true);
    o.pm_qos = pnh.param("pm_qos", true);
    const Status st = hold_.start(o);
    if (!st.ok()) {
      NODELET_ERROR("%s; the CPUs are not held", st.message.c_str());
      return;
    }
    NODELET_INFO("holding the CPUs: %d SCHED_IDLE spinner(s), PM QoS 0 us request %s", hold_.spinners(),
                 hold_.latencyRequestHeld() ? "held" : (o.pm_qos ? "refused (needs root)" : "off"));
  }

  CpuHold hold_;
};

}  // namespace ravven_tag

PLUGINLIB_EXPORT_CLASS(ravven_tag::CpuHoldNodelet, nodelet::Nodelet)
