#!/usr/bin/env bash
# The test command: sets up (or reuses) .venv, then runs the whole suite, linters included.
# Extra arguments go to pytest, e.g. scripts/test.sh -k observer
#
# The suite in shards (BTSMC_TEST_SHARD, test/conftest.py), each with ROS domain ids of
# its own. The tests that start DDS (marked dds) mostly wait on real time: those that
# keep to the wall clock in the first shard, at normal priority. Beside it, at idle
# priority (SCHED_IDLE where chrt exists, else nice 19), so that they take only what it
# leaves: the DDS tests whose outcome does not hang on the load (marked load_free:
# lockstep runs, counts; at nice 10 beside it the wall-clock shard missed its timing
# bounds), and the rest, CPU-bound, in two shards by file. Then the tests that measure
# wall-clock timing (marked quiet), alone. The first DDS shard prints as it goes, the
# others' output follows when all are done; the status fails if any fails.
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh" || exit $?
cd "$root"
py="$root/.venv/bin/python"
logs="$(mktemp -d "${TMPDIR:-/tmp}/btsmc-test.XXXXXX")"
trap 'rm -rf "$logs"' EXIT
idle=(nice -n 19)
if command -v chrt >/dev/null && chrt --idle 0 true 2>/dev/null; then idle=(chrt --idle 0); fi
pids=()
run() {  # run NAME SHARD COMMAND...: in the background, its output to $logs/NAME
  local name="$1" shard="$2"; shift 2
  BTSMC_TEST_SHARD="$shard" "$@" >"$logs/$name" 2>&1 &
  pids+=($!)
}
run cpu0 0/2 "${idle[@]}" "$py" -m pytest -q -p no:cacheprovider -m "not dds" "$@"
run cpu1 1/2 "${idle[@]}" "$py" -m pytest -q -p no:cacheprovider -m "not dds" "$@"
run dds1 1/2 "${idle[@]}" "$py" -m pytest -q -p no:cacheprovider -m dds "$@"
trap 'kill "${pids[@]}" 2>/dev/null; rm -rf "$logs"' INT TERM
echo "== tests that start DDS (shard 1 of 2)"
BTSMC_TEST_SHARD=0/2 "$py" -m pytest -q -p no:cacheprovider -m dds "$@"
rcs=($?)
for p in "${pids[@]}"; do wait "$p"; rcs+=($?); done
# What measures wall-clock timing (marked quiet), alone once the others are done.
BTSMC_TEST_SHARD=quiet "$py" -m pytest -q -p no:cacheprovider "$@" >"$logs/quiet" 2>&1
rcs+=($?)
for name in dds1 cpu0 cpu1 quiet; do
  case "$name" in
    dds1) echo "== tests that start DDS (shard 2 of 2)" ;;
    quiet) echo "== tests that measure wall-clock timing, run alone" ;;
    cpu0) echo "== the other tests (shard 1 of 2)" ;;
    cpu1) echo "== the other tests (shard 2 of 2)" ;;
  esac
  cat "$logs/$name"
done
# 5: no test selected (a -k that picks from some shards only) is not a failure of a shard.
all5=1
for rc in "${rcs[@]}"; do
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 5 ]; then exit "$rc"; fi
  [ "$rc" -ne 5 ] && all5=0
done
[ "$all5" -eq 1 ] && exit 5
exit 0
