<!-- The ravven_tag detector on one camera: a nodelet manager and the nodelets of one backend.
       backend:=chain      one nodelet per stage (Preprocess, Gradient, KirschBinarize, Segmenter,
                           QuadDecodePose): the thesis's streaming pipeline, each stage's output a topic
       backend:=fused      ravven_tag/Detector, stages 1-8 in one callback (same detections as chain)
       backend:=apriltag3  ravven_tag/AprilTag3Detector, libapriltag itself (the reference)
       backend:=fpga       ravven_tag/FpgaFrontend (stages 1-5 from the FPGA, or the emulated device
                           fed by fpga_emulator) + QuadDecodePose: launch/include/fpga_backend.launch
     All three publish tag_detections, tf (camera frame -> tag_<id>), tag_detections_image and
     stage_timings in the namespace this file is included in. Example:
       roslaunch ravven_tag pipeline.launch backend:=chain image:=/camera/image_raw camera_info:=/camera/camera_info -->
<launch>
  <arg name="backend" default="fused" doc="chain | fused | apriltag3 | fpga"/>
  <arg name="image" default="image" doc="input image topic (mono8, rgb8 or bgr8)"/>
  <arg name="camera_info" default="camera_info" doc="its sensor_msgs/CameraInfo"/>
  <arg name="manager" default="ravven_tag_manager" doc="nodelet manager name"/>
  <arg name="start_manager" default="true" doc="false: load into an existing manager called $(arg manager)"/>
  <arg name="num_worker_threads" default="4" doc="the manager's callback threads"/>
  <arg name="realtime_priority" default="0"
       doc="1..99: the manager and all its threads run under SCHED_FIFO at this priority (scripts/realtime_exec; needs root or CAP_SYS_NICE, else a warning and normal scheduling); 0: normal scheduling"/>
  <arg name="tags" default="$(find ravven_tag)/launch/tags_flight.yaml"
       doc="YAML with families, tag_size, standalone_tags, loaded into the detecting nodelet"/>
  <arg name="publish_tf" default="true"/>
  <arg name="tag_frame_prefix" default="tag_"/>
  <arg name="queue_size" default="5" doc="input queue of every nodelet (frames beyond it are dropped)"/>
  <arg name="output" default="screen"/>
  <arg name="threads" default="2" doc="threads per frame in every ravven nodelet (row and candidate bands; same output); 2: the Zynq 7020 and this project's reference machine have two cores"/>
  <arg name="inline_chain" default="true"
       doc="chain: stages 2..5 run inside their upstream's publish call (no hand-over to the manager's threads; common/stage_nodelet.h); false: through the manager's queues"/>
  <arg name="inline_camera" default="false"
       doc="true: the first nodelet takes image and camera_info inside the camera driver's publish call (only for a driver nodelet in this manager; common/stage_nodelet.h cameraNodeHandle); false: through the manager's queues"/>
  <arg name="hold_cpus" default="false"
       doc="true: load ravven_tag/CpuHold into the manager, which keeps every CPU from going idle (a SCHED_IDLE spinner per CPU, a 0 us PM QoS request): for a VM or a deep-sleeping x86, whose idle CPUs wake late; costs the idle time as CPU (power)"/>
  <arg name="fpga_source" default="file" doc="fpga backend: uio | devmem | file"/>
  <arg name="device" default="/tmp/ravven_fpga" doc="fpga backend: /dev/uioN, /dev/mem or the emulated device file"/>
  <arg name="fpga_emulator" default="true" doc="fpga backend: start fpga_emulator on the image topic"/>
  <arg name="fpga_failover" default="false" doc="fpga backend: CPU front end on a stalled stream"/>
  <arg name="fpga_stall_timeout" default="0" doc="fpga backend: s without a frame before the stream counts as stalled; 0: from the camera's frame period"/>

  <!-- An unknown backend stops the launch here: the lookup fails with a KeyError naming it. -->
  <arg name="_backend_is_known" value="$(eval {'chain': 1, 'fused': 1, 'apriltag3': 1, 'fpga': 1}[backend])"/>

  <node if="$(arg start_manager)" pkg="nodelet" type="nodelet" name="$(arg manager)" args="manager"
        output="$(arg output)" launch-prefix="$(find ravven_tag)/scripts/realtime_exec $(arg realtime_priority)">
    <param name="num_worker_threads" value="$(arg num_worker_threads)"/>
  </node>

  <node if="$(arg hold_cpus)" pkg="nodelet" type="nodelet" name="cpu_hold" args="load ravven_tag/CpuHold $(arg manager)"
        output="$(arg output)"/>

  <group if="$(eval backend == 'chain')">
    <node pkg="nodelet" type="nodelet" name="preprocess" args="load ravven_tag/Preprocess $(arg manager)"
          output="$(arg output)">
      <remap from="image" to="$(arg image)"/>
      <param name="queue_size" value="$(arg queue_size)"/>
      <param name="threads" value="$(arg threads)"/>
      <param name="inline_camera" value="$(arg inline_camera)"/>
    </node>
    <node pkg="nodelet" type="nodelet" name="gradient" args="load ravven_tag/Gradient $(arg manager)"
          output="$(arg output)">
      <param name="queue_size" value="$(arg queue_size)"/>
      <param name="threads" value="$(arg threads)"/>
      <param name="inline_input" value="$(arg inline_chain)"/>
    </node>
    <node pkg="nodelet" type="nodelet" name="kirsch_binarize" args="load ravven_tag/KirschBinarize $(arg manager)"
          output="$(arg output)">
      <param name="queue_size" value="$(arg queue_size)"/>
      <param name="threads" value="$(arg threads)"/>
      <param name="inline_input" value="$(arg inline_chain)"/>
    </node>
    <node pkg="nodelet" type="nodelet" name="segmenter" args="load ravven_tag/Segmenter $(arg manager)"
          output="$(arg output)">
      <param name="queue_size" value="$(arg queue_size)"/>
      <param name="threads" value="$(arg threads)"/>
      <param name="inline_input" value="$(arg inline_chain)"/>
    </node>
    <node pkg="nodelet" type="nodelet" name="quad_decode_pose" args="load ravven_tag/QuadDecodePose $(arg manager)"
          output="$(arg output)">
      <remap from="camera_info" to="$(arg camera_info)"/>
      <rosparam command="load" file="$(arg tags)"/>
      <param name="queue_size" value="$(arg queue_size)"/>
      <param name="publish_tf" value="$(arg publish_tf)"/>
      <param name="tag_frame_prefix" value="$(arg tag_frame_prefix)"/>
      <param name="threads" value="$(arg threads)"/>
      <param name="inline_input" value="$(arg inline_chain)"/>
      <param name="inline_camera" value="$(arg inline_camera)"/>
    </node>
  </group>

  <group if="$(eval backend == 'fused')">
    <node pkg="nodelet" type="nodelet" name="detector" args="load ravven_tag/Detector $(arg manager)"
          output="$(arg output)">
      <remap from="image" to="$(arg image)"/>
      <remap from="camera_info" to="$(arg camera_info)"/>
      <rosparam command="load" file="$(arg tags)"/>
      <param name="queue_size" value="$(arg queue_size)"/>
      <param name="publish_tf" value="$(arg publish_tf)"/>
      <param name="tag_frame_prefix" value="$(arg tag_frame_prefix)"/>
      <param name="threads" value="$(arg threads)"/>
      <param name="inline_camera" value="$(arg inline_camera)"/>
    </node>
  </group>

  <group if="$(eval backend == 'apriltag3')">
    <node pkg="nodelet" type="nodelet" name="apriltag3_detector" args="load ravven_tag/AprilTag3Detector $(arg manager)"
          output="$(arg output)">
      <remap from="image" to="$(arg image)"/>
      <remap from="camera_info" to="$(arg camera_info)"/>
      <rosparam command="load" file="$(arg tags)"/>
      <param name="queue_size" value="$(arg queue_size)"/>
      <param name="publish_tf" value="$(arg publish_tf)"/>
      <param name="tag_frame_prefix" value="$(arg tag_frame_prefix)"/>
      <param name="inline_camera" value="$(arg inline_camera)"/>
    </node>
  </group>

  <include if="$(eval backend == 'fpga')" file="$(find ravven_tag)/launch/include/fpga_backend.launch">
    <arg name="manager" value="$(arg manager)"/> <arg name="image" value="$(arg image)"/>
    <arg name="camera_info" value="$(arg camera_info)"/> <arg name="tags" value="$(arg tags)"/>
    <arg name="publish_tf" value="$(arg publish_tf)"/> <arg name="tag_frame_prefix" value="$(arg tag_frame_prefix)"/>
    <arg name="queue_size" value="$(arg queue_size)"/> <arg name="output" value="$(arg output)"/>
    <arg name="source" value="$(arg fpga_source)"/> <arg name="device" value="$(arg device)"/>
    <arg name="emulator" value="$(arg fpga_emulator)"/> <arg name="failover" value="$(arg fpga_failover)"/>
    <arg name="stall_timeout" value="$(arg fpga_stall_timeout)"/>
  </include>
</launch>
