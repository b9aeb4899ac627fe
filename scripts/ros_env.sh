# Sourced by the scripts: the venv's ROS 2 on PATH, and DDS kept on this machine.
# ROS_DOMAIN_ID is kept when set; otherwise one is derived from the shell's pid so that
# two runs side by side do not hear each other.
root="${root:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)}"
export PATH="$root/.venv/bin:$PATH"
export AMENT_PREFIX_PATH="$root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 100) + 1 ))}"
export PYTHONUNBUFFERED=1

# start NAME LOGFILE CMD...: start a node in the background, remember its pid.
node_pids=()
node_logs=()
start() {
  local name="$1" log="$2"; shift 2
  "$@" > "$log" 2>&1 &
  node_pids+=("$!")
  node_logs+=("$log")
  echo "started $name (pid $!)" >&2
}

# first_dead: print the log of the first started node that has exited, if any.
first_dead() {
  local i
  for i in "${!node_logs[@]}"; do
    kill -0 "${node_pids[$i]}" 2>/dev/null || { echo "${node_logs[$i]}"; return 0; }
  done
  return 1
}

# stop_all: SIGINT every started node by pid, wait up to 10 s, then SIGKILL the rest.
stop_all() {
  local pid i
  for pid in "${node_pids[@]}"; do kill -INT "$pid" 2>/dev/null || true; done
  for i in $(seq 100); do
    local alive=0
    for pid in "${node_pids[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.1
  done
  for pid in "${node_pids[@]}"; do kill -KILL "$pid" 2>/dev/null || true; done
  for pid in "${node_pids[@]}"; do wait "$pid" 2>/dev/null || true; done
  node_pids=()
  node_logs=()
}
