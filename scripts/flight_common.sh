# Shared by demo_flight.sh and demo_localize.sh (sourced, not run): the processes a demo starts
# are stopped on exit, newest first; the flight bag is made once; a roscore is started when none
# answers at ROS_MASTER_URI. Callers set TAG (the log prefix) and OUT (an absolute directory).
pids=()
cleanup() {
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
    kill -INT "${pids[i]}" 2>/dev/null || true
    wait "${pids[i]}" 2>/dev/null || true
  done
}
trap cleanup EXIT

# ensure_bag BAG [make_flight_bag options...]
ensure_bag() {
  local bag=$1
  shift
  if [ ! -s "$bag" ]; then
    echo "[$TAG] generating $bag (15 s, 900 frames; takes a minute or two)"
    rosrun ravven_tag make_flight_bag "$bag.tmp" "$@" && mv "$bag.tmp" "$bag"
  fi
}

ensure_roscore() {
  rosnode list >/dev/null 2>&1 && return 0
  local uri=${ROS_MASTER_URI:-http://localhost:11311}
  echo "[$TAG] starting roscore at $uri"
  roscore -p "$(echo "$uri" | sed -E 's/.*:([0-9]+).*/\1/')" >"$OUT/roscore_$TAG.log" 2>&1 &
  pids+=($!)
  for _ in $(seq 50); do rosnode list >/dev/null 2>&1 && break; sleep 0.2; done
  rosnode list >/dev/null 2>&1 || { echo "[$TAG] roscore did not start (see $OUT/roscore_$TAG.log)"; exit 1; }
}
