#!/usr/bin/env bash
# The demo: renders the built-in synthetic scene (six tag36h11 tags, 752x480), runs the front end
# on it and writes a picture of every stage output (thesis Figs. 5.28-5.52), then does the same for
# AprilTag 3's regression photos (test/data/apriltag-test) and, when it is beside the checkout,
# ViSP's photo (../shared/peer-data/visp-apriltag; GPL-2, not in the repository).
# Usage: scripts/demo.sh OUTDIR   (`make demo` calls it after sourcing .ws/devel/setup.bash)
set -uo pipefail
shopt -s nullglob

out=${1:?usage: scripts/demo.sh OUTDIR}
root=$(cd "$(dirname "$0")/.." && pwd)
data="$root/test/data/apriltag-test"
visp=$(cd "$root/../shared/peer-data/visp-apriltag" 2>/dev/null && pwd) || visp=""

# A tool: rosrun when ROS knows the package, else on PATH, else the catkin devel build.
tool() {
  if command -v rosrun >/dev/null 2>&1 && rospack find ravven_tag >/dev/null 2>&1; then
    echo "rosrun ravven_tag $1"
  elif command -v "$1" >/dev/null 2>&1; then
    echo "$1"
  elif [ -x "$root/.ws/devel/lib/ravven_tag/$1" ]; then
    echo "$root/.ws/devel/lib/ravven_tag/$1"
  else
    echo "demo.sh: the $1 tool is not built (make build)" >&2
    return 1
  fi
}
read -r -a stages <<< "$(tool stages)" || exit 1
read -r -a detect <<< "$(tool detect)" || exit 1

mkdir -p "$out" || exit 1
status=0
echo "== synthetic scene -> $out/demo_scene"
"${stages[@]}" --demo --out "$out" || status=1

peer_outputs=()
photo_dirs=("$data/")
if [ -n "$visp" ]; then photo_dirs+=("$visp/"); else echo "(optional ViSP photo not found beside the checkout: left out)"; fi
for dir in "${photo_dirs[@]}"; do
  name=$(basename "$dir")
  images=("$dir"*.jpg "$dir"*.png)
  [ ${#images[@]} -gt 0 ] || continue
  echo "== photos $name (${#images[@]} images) -> $out/photos/$name"
  "${stages[@]}" "${images[@]}" --out "$out/photos/$name" || status=1
  for img in "${images[@]}"; do
    stem=$(basename "${img%.*}")
    peer_outputs+=("$out/photos/$name/$stem/segments_all.png")
  done
done

# Detection on the same frames, ravven (fused, stages 1-8) beside AprilTag 3, 20 runs each.
echo
echo "== detect: the built-in scene (fx=fy=600, cx=376, cy=240, tags 0.16 m), ravven then AprilTag 3"
echo "   FILE ID HAMMING MARGIN x0 y0 x1 y1 x2 y2 x3 y3 tx ty tz qx qy qz qw (AprilTag 3 corner convention)"
for backend in ravven apriltag3; do
  echo "-- backend $backend"
  "${detect[@]}" --backend "$backend" --camera 600,600,376,240 --tag-size 0.16 --repeat 20 \
    --annotate "$out/detections/$backend" "$out/demo_scene/input.png" || status=1
done
if [ -n "$visp" ] && [ -f "$visp/AprilTag.png" ]; then
  echo "== detect: ViSP photo (12 tags of 0.053 m), ravven then AprilTag 3"
  for backend in ravven apriltag3; do
    echo "-- backend $backend"
    "${detect[@]}" --backend "$backend" --camera 615.1675,615.1675,312.1890,243.4374 --tag-size 0.053 \
      --repeat 20 --annotate "$out/detections/$backend" "$visp/AprilTag.png" || status=1
  done
fi
if [ -d "$data" ]; then
  at=("$data"/*.jpg)
  echo "== detect: AprilTag 3's regression photos (${#at[@]}), detections per backend"
  for backend in ravven apriltag3; do
    echo "-- backend $backend: $("${detect[@]}" --backend "$backend" --repeat 5 --annotate "$out/detections/$backend" "${at[@]}" | tail -1)"
  done
fi

echo
echo "== the flight: a synthetic 60 Hz flight bag played through pipeline.launch (the fused nodelet)"
bash "$(dirname "${BASH_SOURCE[0]}")/demo_flight.sh" "$out/flight" fused || status=1
echo
echo "== localization: the same flight, the drone's pose in map from the tag map (ravven and AprilTag 3)"
bash "$(dirname "${BASH_SOURCE[0]}")/demo_localize.sh" "$out/flight" || status=1

echo
echo "Detections drawn (outline, corner 0 in red, family and id), one folder per backend:"
for f in "$out"/detections/ravven/*_detections.png; do echo "  $f"; done
echo "  (the same names under $out/detections/apriltag3/)"
echo
echo "Stage pictures (one folder per image, one PNG per stage output):"
for f in input.png ground_truth.txt gray.png smoothed.png magnitude.png theta.png kirsch_N.png \
         binary_N.png segments_N.png segments_all.png; do
  [ -e "$out/demo_scene/$f" ] && echo "  $out/demo_scene/$f"
done
echo "  (also kirsch_/binary_/segments_ NW, W, SW in the same folder)"
for f in "${peer_outputs[@]}"; do
  [ -e "$f" ] && echo "  $f"
done
echo "The flight: $out/flight/flight_track.png (estimated against true position), $out/flight/bag_bench.json"
echo "Localization: $out/flight/localize_track.png (pose in map against the truth), $out/flight/localize.json"
exit $status
