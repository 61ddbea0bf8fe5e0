<!-- The nodelets of ravven_tag: one per pipeline stage (docs/design.md "Pipeline": one stage name everywhere),
     the fused detector, and AprilTag 3 (libapriltag) as the reference. -->
<library path="lib/libravven_tag_nodelets">
  <class name="ravven_tag/Preprocess" type="ravven_tag::PreprocessNodelet" base_class_type="nodelet::Nodelet">
    <description>Stage 1: grayscale + Gaussian (preprocess/gray, preprocess/smoothed).</description>
  </class>
  <class name="ravven_tag/Gradient" type="ravven_tag::GradientNodelet" base_class_type="nodelet::Nodelet">
    <description>Stage 2: fixed-point CORDIC gradient magnitude and angle (gradient/planes).</description>
  </class>
  <class name="ravven_tag/KirschBinarize" type="ravven_tag::KirschBinarizeNodelet" base_class_type="nodelet::Nodelet">
    <description>Stages 3-4: Kirsch compass masks and adaptive hysteresis binarization (binarize/planes).</description>
  </class>
  <class name="ravven_tag/Segmenter" type="ravven_tag::SegmenterNodelet" base_class_type="nodelet::Nodelet">
    <description>Stage 5: single-pass connected components, one segment per blob (segmenter/segments).</description>
  </class>
  <class name="ravven_tag/QuadDecodePose" type="ravven_tag::QuadDecodePoseNodelet" base_class_type="nodelet::Nodelet">
    <description>Stages 6-8: quads, decode, pose from segments + gray + camera_info (tag_detections, tf).</description>
  </class>
  <class name="ravven_tag/Detector" type="ravven_tag::DetectorNodelet" base_class_type="nodelet::Nodelet">
    <description>Stages 1-8 fused in one callback (tag_detections, tf).</description>
  </class>
  <class name="ravven_tag/FpgaFrontend" type="ravven_tag::FpgaFrontendNodelet" base_class_type="nodelet::Nodelet">
    <description>Stages 1-5 on the FPGA: decodes the device's frames (UIO, /dev/mem or the emulator's file) into preprocess/gray + segmenter/segments, with stall detection and CPU failover.</description>
  </class>
  <class name="ravven_tag/AprilTag3Detector" type="ravven_tag::AprilTag3DetectorNodelet" base_class_type="nodelet::Nodelet">
    <description>The reference: libapriltag's AprilTag 3 detector with the same outputs.</description>
  </class>
  <class name="ravven_tag/CpuHold" type="ravven_tag::CpuHoldNodelet" base_class_type="nodelet::Nodelet">
    <description>No topics: keeps the manager's CPUs from going idle while loaded (SCHED_IDLE spinners, PM QoS 0 us), for hosts whose idle CPUs wake late (VMs, deep C-states); pipeline.launch hold_cpus:=true.</description>
  </class>
  <class name="ravven_tag/Localizer" type="ravven_tag::LocalizerNodelet" base_class_type="nodelet::Nodelet">
    <description>Stage 9: camera and base_link pose in the map from the tag_detections of any backend and a tag map (tf map -> base_link or map -> odom, ~pose, ~odometry, ~markers).</description>
  </class>
</library>
