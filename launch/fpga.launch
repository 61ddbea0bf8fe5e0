<!-- ravven_tag on the Zynq (docs/zynq.md): the FPGA does stages 1-5, the ARM cores decode its
     frame buffers and run stages 6-8. One nodelet manager with ravven_tag/FpgaFrontend and
     ravven_tag/QuadDecodePose (launch/include/fpga_backend.launch).
       On the drone:    roslaunch ravven_tag fpga.launch source:=uio device:=/dev/uio0 camera_info:=/camera/camera_info
       Through /dev/mem (no UIO driver; only the windows given are touched):
                        roslaunch ravven_tag fpga.launch source:=devmem device:=/dev/mem register_base:=0x43C00000 buffer_base:=0x1F000000 buffer_size:=0x1000000
       Without a Zynq:  roslaunch ravven_tag fpga.launch emulator:=true image:=/camera/image_raw
                        (fpga_emulator runs the bit-exact model into /tmp/ravven_fpga)
       With failover:   add failover:=true image:=/camera/image_raw (the CPU front end takes over while
                        the stream is stalled, and hands back when frames resume) -->
<launch>
  <arg name="source" default="uio" doc="uio | devmem | file"/>
  <arg name="device" default="/dev/uio0"/>
  <arg name="register_base" default="0"/>
  <arg name="buffer_base" default="0"/>
  <arg name="buffer_size" default="0"/>
  <arg name="emulator" default="false"/>
  <arg name="emulator_args" default=""/>
  <arg name="image" default="image"/>
  <arg name="camera_info" default="camera_info"/>
  <arg name="tags" default="$(find ravven_tag)/launch/tags_flight.yaml"/>
  <arg name="stall_timeout" default="0"/>
  <arg name="failover" default="false"/>
  <arg name="frame_id" default="camera"/>
  <arg name="publish_tf" default="true"/>
  <arg name="manager" default="ravven_tag_manager"/>
  <arg name="num_worker_threads" default="2" doc="the Zynq 7020 has two Cortex-A9 cores"/>
  <arg name="output" default="screen"/>

  <node pkg="nodelet" type="nodelet" name="$(arg manager)" args="manager" output="$(arg output)">
    <param name="num_worker_threads" value="$(arg num_worker_threads)"/>
  </node>
  <include file="$(find ravven_tag)/launch/include/fpga_backend.launch">
    <arg name="manager" value="$(arg manager)"/>
    <arg name="source" value="$(eval 'file' if emulator else source)"/>
    <arg name="device" value="$(eval '/tmp/ravven_fpga' if emulator and device == '/dev/uio0' else device)"/>
    <arg name="register_base" value="$(arg register_base)"/>
    <arg name="buffer_base" value="$(arg buffer_base)"/>
    <arg name="buffer_size" value="$(arg buffer_size)"/>
    <arg name="emulator" value="$(arg emulator)"/>
    <arg name="emulator_args" value="$(arg emulator_args)"/>
    <arg name="image" value="$(arg image)"/>
    <arg name="camera_info" value="$(arg camera_info)"/>
    <arg name="tags" value="$(arg tags)"/>
    <arg name="stall_timeout" value="$(arg stall_timeout)"/>
    <arg name="failover" value="$(arg failover)"/>
    <arg name="frame_id" value="$(arg frame_id)"/>
    <arg name="publish_tf" value="$(arg publish_tf)"/>
    <arg name="output" value="$(arg output)"/>
  </include>
</launch>
