#!/usr/bin/env bash
# The synthetic flight demo (docs/flight_bag.md): generates the flight bag once (OUTDIR/flight.bag),
# plays it through pipeline.launch (demo.launch: rosbag play -> nodelets), and prints the detections
# and the camera track they imply as it goes, then the achieved rate, the latency and the pose error;
# writes OUTDIR/flight_track.png (estimated vs true camera position) and OUTDIR/bag_bench.json.
#   usage: scripts/demo_flight.sh OUTDIR [BACKEND]      (BACKEND: fused (default), chain, apriltag3)
# Needs the package built and sourced (make build; source .ws/devel/setup.bash). Starts a roscore
# when none answers at ROS_MASTER_URI and stops it (and everything it started) on exit.
set -euo pipefail
export PATH=/usr/bin:/bin:$PATH   # Debian's ROS tools need Debian's python3

OUT=${1:?usage: demo_flight.sh OUTDIR [chain|fused|apriltag3]}
BACKEND=${2:-fused}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
BAG=$OUT/flight.bag

TAG=demo_flight
source "$(dirname "${BASH_SOURCE[0]}")/flight_common.sh"

ensure_bag "$BAG"

ensure_roscore

# The monitor first, so it sees the first frame; demo.launch waits 3 s before playing.
rosrun ravven_tag bag_bench "$BAG" --monitor /ravven_tag --out "$OUT" &
monitor=$!
roslaunch ravven_tag demo.launch bag:="$BAG" backend:="$BACKEND" output:=log >"$OUT/demo_launch.log" 2>&1 &
pids+=($!)
status=0
wait "$monitor" || status=$?
echo "[demo_flight] plot: $OUT/flight_track.png  (launch log: $OUT/demo_launch.log)"
exit $status
