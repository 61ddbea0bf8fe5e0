#!/usr/bin/env bash
# The demo: renders the built-in synthetic scene (six tag36h11 tags, 752x480), runs the front end
# on it and writes a picture of every stage output (thesis Figs. 5.28-5.52), then does the same for
# the peer photos in ../shared/peer-data/*/ when they are there.
# Usage: scripts/demo.sh OUTDIR   (`make demo` calls it after sourcing .ws/devel/setup.bash)
set -uo pipefail
shopt -s nullglob

out=${1:?usage: scripts/demo.sh OUTDIR}
root=$(cd "$(dirname "$0")/.." && pwd)
peer=$(cd "$root/../shared/peer-data" 2>/dev/null && pwd) || peer=""

# The tool: rosrun when ROS knows the package, else `stages` on PATH, else the catkin devel build.
if command -v rosrun >/dev/null 2>&1 && rospack find ravven_tag >/dev/null 2>&1; then
  stages=(rosrun ravven_tag stages)
elif command -v stages >/dev/null 2>&1; then
  stages=(stages)
elif [ -x "$root/.ws/devel/lib/ravven_tag/stages" ]; then
  stages=("$root/.ws/devel/lib/ravven_tag/stages")
else
  echo "demo.sh: the stages tool is not built (make build)" >&2
  exit 1
fi

mkdir -p "$out" || exit 1
status=0
echo "== synthetic scene -> $out/demo_scene"
"${stages[@]}" --demo --out "$out" || status=1

peer_outputs=()
if [ -n "$peer" ] && [ -d "$peer" ]; then
  for dir in "$peer"/*/; do
    name=$(basename "$dir")
    images=("$dir"*.jpg "$dir"*.png)
    [ ${#images[@]} -gt 0 ] || continue
    echo "== peer data $name (${#images[@]} images) -> $out/peer-data/$name"
    "${stages[@]}" "${images[@]}" --out "$out/peer-data/$name" || status=1
    for img in "${images[@]}"; do
      stem=$(basename "${img%.*}")
      peer_outputs+=("$out/peer-data/$name/$stem/segments_all.png")
    done
  done
else
  echo "peer data not found, skipped"
fi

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
exit $status
