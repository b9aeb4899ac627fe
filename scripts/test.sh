#!/usr/bin/env bash
# The test command: sets up (or reuses) .venv, then runs the whole suite, linters included.
# Extra arguments go to pytest, e.g. scripts/test.sh -k observer
#
# The suite in groups of shards (BTSMC_TEST_SHARD=group:k/n, test/conftest.py), each
# shard with ROS domain ids of its own, side by side. Most DDS tests wait on real time
# and take a third of a core: those that keep to the wall clock (group clock) in two
# shards at normal priority. Beside them, at idle priority (SCHED_IDLE where chrt
# exists, else nice 19), so that they take only what those leave: the DDS tests whose
# outcome does not hang on the load (marked load_free: lockstep runs, counts; at nice 10
# beside them a wall-clock test missed its timing bounds) and the rest, CPU-bound, two
# shards each. Then the tests that measure wall-clock timing (marked quiet), in two
# shards with nothing else running. The first shard prints as it goes, the others'
# output follows when all are done; the status fails if any fails.
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh" || exit $?
cd "$root"
py="$root/.venv/bin/python"
logs="$(mktemp -d "${TMPDIR:-/tmp}/btsmc-test.XXXXXX")"
pids=()
trap 'kill "${pids[@]}" 2>/dev/null; rm -rf "$logs"' EXIT INT TERM
idle=(nice -n 19)
if command -v chrt >/dev/null && chrt --idle 0 true 2>/dev/null; then idle=(chrt --idle 0); fi
args=("$@")  # pytest's extra arguments, for every shard
run() {  # run SHARD COMMAND...: in the background, its output to $logs/SHARD
  local shard="$1"; shift
  BTSMC_TEST_SHARD="$shard" "$@" -m pytest -q -p no:cacheprovider "${args[@]}" \
    >"$logs/${shard/\//-}" 2>&1 &
  pids+=($!)
}
rcs=()
waitall() { for p in "${pids[@]}"; do wait "$p"; rcs+=($?); done; pids=(); }
order=()
for shard in clock:1/2 lockstep:0/2 lockstep:1/2 cpu:0/2 cpu:1/2; do
  case "$shard" in
    clock:*) run "$shard" "$py" ;;
    *) run "$shard" "${idle[@]}" "$py" ;;
  esac
  order+=("$shard")
done
echo "== clock:0/2: DDS tests that keep to the wall clock (shard 1 of 2)"
BTSMC_TEST_SHARD=clock:0/2 "$py" -m pytest -q -p no:cacheprovider "${args[@]}"
rcs+=($?)
waitall
# What measures wall-clock timing (marked quiet), once the others are done.
run quiet:0/2 "$py"
run quiet:1/2 "$py"
order+=(quiet:0/2 quiet:1/2)
waitall
for shard in "${order[@]}"; do
  case "$shard" in
    clock:*) what="DDS tests that keep to the wall clock" ;;
    lockstep:*) what="DDS tests whose outcome does not hang on the load" ;;
    cpu:*) what="the tests that do not start DDS" ;;
    quiet:*) what="tests that measure wall-clock timing, with nothing else running" ;;
  esac
  echo "== $shard: $what"
  cat "$logs/${shard/\//-}"
done
# 5: no test selected (a -k that picks from some shards only) is not a failure of a shard.
all5=1
for rc in "${rcs[@]}"; do
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 5 ]; then exit "$rc"; fi
  [ "$rc" -ne 5 ] && all5=0
done
[ "$all5" -eq 1 ] && exit 5
exit 0
