#!/usr/bin/env bash
# Stage 9 `localize` on the synthetic flight (docs/localization.md "On the flight bag"): generates
# the flight bag and its tag map once (OUTDIR/flight.bag, OUTDIR/flight_map.yaml), runs
# localize_bench on it for the fused and AprilTag 3 backends (one process, real nodelets + the
# Localizer nodelet), prints the error table and writes OUTDIR/localize_track.png (estimated track
# in map against the truth, with the error figures) and OUTDIR/localize.json.
#   usage: scripts/demo_localize.sh OUTDIR [BACKENDS]     (BACKENDS default fused,apriltag3; or all)
# Needs the package built and sourced. Starts a roscore when none answers at ROS_MASTER_URI and
# stops it on exit.
set -euo pipefail
export PATH=/usr/bin:/bin:$PATH   # Debian's ROS tools need Debian's python3

OUT=${1:?usage: demo_localize.sh OUTDIR [fused,apriltag3|all]}
BACKENDS=${2:-fused,apriltag3}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
BAG=$OUT/flight.bag
MAP=$OUT/flight_map.yaml

TAG=demo_localize
source "$(dirname "${BASH_SOURCE[0]}")/flight_common.sh"

ensure_bag "$BAG" --map "$MAP"
# A bag made by demo_flight.sh has no map beside it: the map is a function of the spec alone.
[ -s "$MAP" ] || rosrun ravven_tag make_flight_bag --map "$MAP"

ensure_roscore

# The corner noise of localizer.launch's default (0.18 px measured on this flight).
rosrun ravven_tag localize_bench "$BAG" --map "$MAP" --backend "$BACKENDS" --corner-sigma 0.2 --out "$OUT" \
  2>"$OUT/localize_bench.log"
echo "[demo_localize] plot: $OUT/localize_track.png  (log: $OUT/localize_bench.log)"
