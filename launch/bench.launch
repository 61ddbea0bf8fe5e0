<!-- bag_bench as a launched node (it needs only a ROS master; it loads the nodelets itself, as
     pipeline.launch names them, under /bag_bench/<backend>). The launch ends with the bench.
       roslaunch ravven_tag bench.launch bag:=/tmp/ravven_tag_flight.bag out:=/tmp/bench -->
<launch>
  <arg name="bag" default="/tmp/ravven_tag_flight.bag" doc="a bag from make_flight_bag"/>
  <arg name="backend" default="all" doc="chain | fused | apriltag3 | all"/>
  <arg name="rate" default="1.0" doc="playback rate factor of the main pass"/>
  <arg name="out" default="bag_bench_out" doc="directory for bag_bench.json and flight_track.png"/>
  <arg name="workers" default="4" doc="nodelet worker threads"/>
  <arg name="threads" default="2" doc="threads per frame in every nodelet (~threads), as pipeline.launch"/>
  <arg name="extra" default="" doc="more bag_bench options, e.g. --no-search"/>
  <node pkg="ravven_tag" type="bag_bench" name="bag_bench" required="true" output="screen"
        args="$(arg bag) --backend $(arg backend) --rate $(arg rate) --out $(arg out) --workers $(arg workers) --threads $(arg threads) $(arg extra)"/>
</launch>
