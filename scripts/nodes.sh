#!/usr/bin/env bash
# Start the btsmc_ros node set without a launch file, for your own scenarios.
#
#   scripts/nodes.sh [--params FILE]... [--namespace NS] [--mode realtime|scaled|lockstep]
#                    [--duration S] [--rate HZ] [--record DIR] [--logs DIR] [--no-sim]
#                    [--one-process] [--view]
#
# Starts reference, observer and controller (and sim_robot unless --no-sim; recorder with
# --record) as background processes in namespace NS, each with recommended.yaml and then
# every --params FILE. Runs until sim_robot ends (--duration S > 0) or Ctrl-C, then stops
# every node by its pid. Two robots: run it twice with two namespaces (each namespace
# gets its own simulated clock, /NS/clock).
# --no-sim: for a real robot publishing odom and taking cmd_vel in NS.
# --one-process: the same nodes in one process on one executor (node_set), log node_set.log.
# --view: also the viewer (Foxglove WebSocket on ws://localhost:8765, viewer.port to change).
set -euo pipefail
root="$(cd -P "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"  # the clone, also through a link
params=() ns="" mode=realtime duration=0 rate="" record="" logs="" sim=1 one=0 view=0
while [ $# -gt 0 ]; do
  case "$1" in
    --params) params+=("$(cd "$(dirname "$2")" && pwd)/$(basename "$2")"); shift 2 ;;
    --namespace) ns="$2"; shift 2 ;;
    --mode) mode="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --rate) rate="$2"; shift 2 ;;
    --record) record="$2"; shift 2 ;;
    --logs) logs="$2"; shift 2 ;;
    --no-sim) sim=0; shift ;;
    --one-process) one=1; shift ;;
    --view) view=1; shift ;;
    -h|--help) sed -n '2,16p' "$0"; exit 0 ;;
    *) echo "nodes.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
case "$mode" in realtime|scaled|lockstep) ;; *) echo "nodes.sh: --mode $mode?" >&2; exit 2 ;; esac
bash "$root/scripts/setup.sh"
source "$root/scripts/ros_env.sh"
logs="${logs:-$(mktemp -d -t btsmc-logs-XXXX)}"
mkdir -p "$logs"
[ -n "$record" ] && mkdir -p "$(dirname "$record")"
P=(--params-file "$root/config/recommended.yaml")
for f in "${params[@]}"; do
  [ -f "$f" ] || { echo "nodes.sh: no params file $f" >&2; exit 2; }
  P+=(--params-file "$f")
done
R=()
# In a namespace, simulated time is the robot's own: /clock is remapped with it, so two
# lockstep robots side by side do not drive each other's clocks.
[ -n "$ns" ] && R=(-r "__ns:=/${ns#/}" -r "/clock:=/${ns#/}/clock")
simtime=false; [ "$mode" != realtime ] && [ "$sim" = 1 ] && simtime=true
n=3; [ -n "$record" ] && n=4
clock_subs=0; [ "$simtime" = true ] && clock_subs=$n
# In one process the nodes share one /clock subscription (common.share_clock).
[ "$simtime" = true ] && [ "$one" = 1 ] && clock_subs=1
exit_at_end=false; [ "$duration" != 0 ] && exit_at_end=true
# rclpy lets a --params-file win over -p, so this script's settings go in a last file.
ov="$logs/nodes_overrides.yaml"
{
  echo "/**:"
  echo "  ros__parameters:"
  echo "    observer: {source: topic}"
  echo "    reference: {source: topic}"
  echo "    clock: {mode: $mode}"
  # Lockstep loses nothing, it only runs late on a loaded machine: wait for the inputs.
  [ "$mode" = lockstep ] && echo "    input_wait: 2.0"
  # ... and commands name the step they answer (TwistStamped), so a late answer to a
  # step sent again is told apart from the answer to this one, by sim_robot and observer.
  [ "$mode" = lockstep ] && echo "    cmd_vel_stamped: true"
  echo "    sim: {duration: $duration, exit_at_end: $exit_at_end${rate:+, rate: $rate}}"
  [ -n "$rate" ] && echo "    expected_rate: $rate"
  # A lockstep bag holds every step only if the recorder is matched with every node's
  # publishers before the first step: sim_robot waits for the recorder to say so.
  wait_rec=false awaited=""
  if [ -n "$record" ] && [ "$mode" = lockstep ]; then
    wait_rec=true
    awaited=", wait_for_publishers: [odom, cmd_vel, reference, disturbance_estimate,"
    awaited+=" disturbance, state_estimate, controller_state]"
  fi
  echo "    lockstep: {min_odom_subscribers: $n, min_clock_subscribers: $clock_subs," \
    "wait_for_recorder: $wait_rec}"
  [ -n "$record" ] && echo "    bag: {path: '$(cd "$(dirname "$record")" && pwd)/$(basename "$record")'$awaited}"
  true
} > "$ov"
P+=(--params-file "$ov")
C=(--ros-args "${R[@]}" "${P[@]}" -p "use_sim_time:=$simtime")

trap stop_all EXIT
trap 'echo "nodes.sh: stopping" >&2; exit 130' INT TERM
[ "$view" = 1 ] && start viewer "$logs/viewer.log" viewer "${C[@]}"
if [ "$one" = 1 ]; then
  set_nodes=""; [ -n "$record" ] && set_nodes="recorder,"
  set_nodes+="observer,reference,controller"; [ "$sim" = 1 ] && set_nodes+=",sim_robot"
  echo "nodes: namespace '${ns:-/}', mode $mode, one process, logs in $logs," \
    "ROS_DOMAIN_ID=$ROS_DOMAIN_ID" >&2
  # sim_robot keeps the system clock inside node_set (it publishes /clock).
  node_set --nodes "$set_nodes" "${C[@]}" > "$logs/node_set.log" 2>&1 &
  simpid=$!
  node_pids+=("$simpid")
  simlog="$logs/node_set.log"
else
  [ -n "$record" ] && start recorder "$logs/recorder.log" recorder "${C[@]}"
  start observer "$logs/observer.log" observer "${C[@]}"
  start reference "$logs/reference.log" reference "${C[@]}"
  start controller "$logs/controller.log" controller "${C[@]}"
  echo "nodes: namespace '${ns:-/}', mode $mode, logs in $logs, ROS_DOMAIN_ID=$ROS_DOMAIN_ID" >&2
  if [ "$sim" = 0 ]; then
    while true; do sleep 1; done
  fi
  sim_robot "${C[@]/use_sim_time:=true/use_sim_time:=false}" > "$logs/sim_robot.log" 2>&1 &
  simpid=$!
  node_pids+=("$simpid")
  simlog="$logs/sim_robot.log"
fi
t0=$(date +%s)
while kill -0 "$simpid" 2>/dev/null; do
  sleep 1
  # A node that died leaves the robot waiting (lockstep) or uncontrolled: stop.
  if dead="$(first_dead)"; then
    echo >&2; echo "nodes.sh: a node exited early, see $dead:" >&2
    tail -n 5 "$dead" >&2
    exit 1
  fi
  line="$(grep -o 'simulated [0-9]* s' "$simlog" | tail -n 1 || true)"
  [ -n "$line" ] && printf '\rnodes: %s of %s s (%s s wall)' "$line" "$duration" \
    "$(( $(date +%s) - t0 ))" >&2
done
echo >&2
status=0
wait "$simpid" || status=$?
[ "$status" = 0 ] || echo "nodes.sh: sim_robot exited with $status, see $simlog" >&2
stop_all
trap - EXIT
echo "nodes: done in $(( $(date +%s) - t0 )) s wall" >&2
exit "$status"
