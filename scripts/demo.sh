#!/usr/bin/env bash
# The main job: the paper's scenario through the real node set (sim_robot, reference,
# observer, controller, recorder as separate processes over DDS), recorded to MCAP, then
# the run metrics (docs/method.md, section 7) and plots computed from the bag.
#
#   scripts/demo.sh [--out DIR] [--preset NAME|FILE] [--duration S] [--rate HZ] [--realtime]
#                   [--one-process] [--view]
#
# Default: lockstep simulated time (as fast as the nodes compute, same result every run);
# --realtime runs against the wall clock; --one-process runs the same nodes in one process
# (node_set); --view serves the run live to Foxglove (ws://localhost:8765; lockstep runs
# fast, add --realtime to watch at the robot's pace). Leaves in DIR: bag/, metrics.json,
# report.md, *.png and logs/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="" preset=recommended duration=60 rate="" realtime=0 one=()
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="$2"; shift 2 ;;
    --preset) preset="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --rate) rate="$2"; shift 2 ;;
    --realtime) realtime=1; shift ;;
    --one-process) one+=(--one-process); shift ;;
    --view) one+=(--view); shift ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "demo.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
bash "$root/scripts/setup.sh"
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
mode=lockstep; [ "$realtime" = 1 ] && mode=realtime
echo "demo: preset $(basename "$params" .yaml), ${duration} s at ${rate} Hz, $mode" >&2
bash "$root/scripts/nodes.sh" --params "$params" --mode "$mode" --duration "$duration" \
  --rate "$rate" --record "$out/bag" --logs "$out/logs" "${one[@]}"
echo "demo: report" >&2
"$root/.venv/bin/btsmc-report" "$out/bag" --out "$out" --preset "$params"
echo "demo: files in $out (bag/, metrics.json, report.md, trajectory.png, errors.png, disturbance.png, commands.png, logs/)"
