#!/usr/bin/env bash
# The test command: sets up (or reuses) .venv, then runs the whole suite, linters included.
# Extra arguments go to pytest, e.g. scripts/test.sh -k observer
#
# Two pytest runs side by side: the tests that start DDS (marked dds, test/conftest.py),
# which mostly wait on real time, one after the other as before; and the rest, CPU-bound,
# at idle priority (SCHED_IDLE where chrt exists, else nice 19), so that they take only
# what the DDS tests leave (a starved node set misses its timing: under nice 15 a lockstep
# recorder fell 0.3 s behind). Their output follows when both are done; the status fails
# if either fails.
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh" || exit $?
cd "$root"
py="$root/.venv/bin/python"
log="$(mktemp "${TMPDIR:-/tmp}/btsmc-test.XXXXXX")"
trap 'rm -f "$log"' EXIT
idle=(nice -n 19)
if command -v chrt >/dev/null && chrt --idle 0 true 2>/dev/null; then idle=(chrt --idle 0); fi
"${idle[@]}" "$py" -m pytest -q -p no:cacheprovider -m "not dds" "$@" >"$log" 2>&1 &
cpu=$!
trap 'kill "$cpu" 2>/dev/null; rm -f "$log"' INT TERM
echo "== tests that start DDS"
"$py" -m pytest -q -p no:cacheprovider -m dds "$@"
rc_dds=$?
wait "$cpu"
rc_cpu=$?
echo "== the other tests"
cat "$log"
# 5: no test selected (a -k that picks from one half only) is not a failure of that half.
for rc in "$rc_dds" "$rc_cpu"; do
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 5 ]; then exit "$rc"; fi
done
if [ "$rc_dds" -eq 5 ] && [ "$rc_cpu" -eq 5 ]; then exit 5; fi
exit 0
