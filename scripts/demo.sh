#!/usr/bin/env bash
# The main job: the paper's scenario through the real node set (sim_robot, reference,
# observer, controller, recorder as separate processes over DDS), recorded to MCAP, then
# the section-6 metrics and plots computed from the bag.
#
#   scripts/demo.sh [--out DIR] [--preset NAME|FILE] [--duration S] [--rate HZ] [--realtime]
#
# Default: lockstep simulated time (as fast as the nodes compute, same result every run);
# --realtime runs against the wall clock. Leaves in DIR: bag/, metrics.json, report.md,
# *.png and logs/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="" preset=recommended duration=60 rate="" realtime=0
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="$2"; shift 2 ;;
    --preset) preset="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --rate) rate="$2"; shift 2 ;;
    --realtime) realtime=1; shift ;;
    -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
    *) echo "demo.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
bash "$root/scripts/setup.sh"
source "$root/scripts/ros_env.sh"
case "$preset" in */*|*.yaml) params="$(cd "$(dirname "$preset")" && pwd)/$(basename "$preset")" ;;
  *) params="$root/config/$preset.yaml" ;; esac
[ -f "$params" ] || { echo "demo.sh: no preset $params" >&2; exit 2; }
out="${out:-$root/runs/demo-$(date +%Y%m%d-%H%M%S)}"
mkdir -p "$out/logs"
out="$(cd "$out" && pwd)"
[ -e "$out/bag" ] && { echo "demo.sh: $out/bag exists already" >&2; exit 2; }
rate="${rate:-$("$root/.venv/bin/python" - "$params" <<'PY'
import sys, yaml
doc = yaml.safe_load(open(sys.argv[1]))
print(doc.get('/**', {}).get('ros__parameters', {}).get('sim', {}).get('rate', 100.0))
PY
)}"
trap stop_all EXIT
trap 'echo "demo.sh: interrupted" >&2; exit 130' INT TERM

P=(--params-file "$root/config/recommended.yaml" --params-file "$params")
if [ "$realtime" = 1 ]; then simtime=false; mode=realtime; else simtime=true; mode=lockstep; fi
common=(-p "use_sim_time:=$simtime")
echo "demo: preset $(basename "$params" .yaml), ${duration} s at ${rate} Hz, $mode, ROS_DOMAIN_ID=$ROS_DOMAIN_ID" >&2
start recorder "$out/logs/recorder.log" recorder --ros-args "${P[@]}" "${common[@]}" -p "bag.path:=$out/bag"
start observer "$out/logs/observer.log" observer --ros-args "${P[@]}" "${common[@]}"
start reference "$out/logs/reference.log" reference --ros-args "${P[@]}" "${common[@]}"
start controller "$out/logs/controller.log" controller --ros-args "${P[@]}" "${common[@]}" \
  -p observer.source:=topic -p reference.source:=topic -p "expected_rate:=$rate"
t0=$(date +%s%N)
elapsed() { echo $(( ($(date +%s%N) - t0) / 1000000000 )); }
# The simulation starts once the four nodes listen on odom (and on /clock in lockstep).
clock_subs=4; [ "$realtime" = 1 ] && clock_subs=0
sim_robot --ros-args "${P[@]}" -p "clock.mode:=$mode" -p "sim.rate:=$rate" \
  -p "sim.duration:=$duration" -p sim.exit_at_end:=true -p lockstep.min_odom_subscribers:=4 \
  -p "lockstep.min_clock_subscribers:=$clock_subs" > "$out/logs/sim_robot.log" 2>&1 &
sim=$!
node_pids+=("$sim")
while kill -0 "$sim" 2>/dev/null; do
  sleep 1
  line="$(grep -o 'simulated [0-9]* s' "$out/logs/sim_robot.log" | tail -n 1 || true)"
  printf '\rdemo: simulated %s of %s s (%s s wall)' "${line#simulated }" "$duration" \
    "$(elapsed)" >&2
done
wait "$sim" || { echo; echo "demo.sh: sim_robot failed, see $out/logs/sim_robot.log" >&2; exit 1; }
wall_ms=$(( ($(date +%s%N) - t0) / 1000000 ))
echo >&2
stop_all
trap - EXIT
echo "demo: scenario done in $((wall_ms / 1000)).$(( (wall_ms % 1000) / 100 )) s wall; report:" >&2
btsmc-report "$out/bag" --out "$out" --preset "$params"
echo "demo: files in $out (bag/, metrics.json, report.md, trajectory.png, errors.png, disturbance.png, commands.png, logs/)"
