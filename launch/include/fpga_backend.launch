<!-- The fpga backend of pipeline.launch (docs/design.md "FPGA backend"): ravven_tag/FpgaFrontend (stages
     1-5 from the FPGA's frame buffers: preprocess/gray + segmenter/segments, the chain's topics)
     followed by the chain's ravven_tag/QuadDecodePose (stages 6-8, unchanged). Loads into the
     manager $(arg manager), which the including file starts. Included by pipeline.launch as
       <include if="$(eval backend == 'fpga')" file="$(find ravven_tag)/launch/include/fpga_backend.launch" pass_all_args="true"/>
     and by fpga.launch. With emulator:=true it also runs fpga_emulator on $(arg image), which writes
     the emulated device file that device:= names (CI, a laptop); on the Zynq device:=/dev/uioN. -->
<launch>
  <arg name="manager" default="ravven_tag_manager"/>
  <arg name="image" default="image" doc="camera topic: the emulator's input, and the CPU failover's"/>
  <arg name="camera_info" default="camera_info"/>
  <arg name="tags" default="$(find ravven_tag)/launch/tags_flight.yaml"/>
  <arg name="publish_tf" default="true"/>
  <arg name="tag_frame_prefix" default="tag_"/>
  <arg name="queue_size" default="5"/>
  <arg name="output" default="screen"/>
  <arg name="source" default="file" doc="file (emulated device) | uio | devmem"/>
  <arg name="device" default="/tmp/ravven_fpga" doc="the emulator's file, /dev/uioN or /dev/mem"/>
  <arg name="register_base" default="0" doc="devmem: physical address of the register page"/>
  <arg name="buffer_base" default="0" doc="devmem: physical address of the frame-buffer ring"/>
  <arg name="buffer_size" default="0" doc="devmem: bytes of the ring"/>
  <arg name="stall_timeout" default="0" doc="s without a frame before the stream counts as stalled; 0: 3 x the longest recent frame interval (any camera rate)"/>
  <arg name="failover" default="false" doc="true: the CPU front end takes over from $(arg image) while stalled"/>
  <arg name="frame_id" default="camera" doc="frame_id of the outputs (the FPGA stream carries none)"/>
  <arg name="emulator" default="false" doc="true: run fpga_emulator on $(arg image) into $(arg device)"/>
  <arg name="emulator_args" default="" doc="extra fpga_emulator options (faults, --buffers N, --basic)"/>

  <node pkg="nodelet" type="nodelet" name="fpga_frontend" args="load ravven_tag/FpgaFrontend $(arg manager)"
        output="$(arg output)">
    <remap from="image" to="$(arg image)"/>
    <param name="source" value="$(arg source)"/>
    <param name="device" value="$(arg device)"/>
    <param name="register_base" value="$(arg register_base)"/>
    <param name="buffer_base" value="$(arg buffer_base)"/>
    <param name="buffer_size" value="$(arg buffer_size)"/>
    <param name="stall_timeout" value="$(arg stall_timeout)"/>
    <param name="failover" value="$(arg failover)"/>
    <param name="frame_id" value="$(arg frame_id)"/>
    <param name="queue_size" value="$(arg queue_size)"/>
  </node>
  <node pkg="nodelet" type="nodelet" name="quad_decode_pose" args="load ravven_tag/QuadDecodePose $(arg manager)"
        output="$(arg output)">
    <remap from="camera_info" to="$(arg camera_info)"/>
    <rosparam command="load" file="$(arg tags)"/>
    <param name="queue_size" value="$(arg queue_size)"/>
    <param name="publish_tf" value="$(arg publish_tf)"/>
    <param name="tag_frame_prefix" value="$(arg tag_frame_prefix)"/>
  </node>
  <node if="$(arg emulator)" pkg="ravven_tag" type="fpga_emulator" name="fpga_emulator"
        args="--device $(arg device) $(arg emulator_args)" output="$(arg output)">
    <remap from="image" to="$(arg image)"/>
  </node>
</launch>
