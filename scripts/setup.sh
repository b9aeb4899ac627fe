#!/usr/bin/env bash
# Create or reuse the project's virtual environment (.venv) with ROS 2 Jazzy from PyPI
# wheels and every pinned dependency, and install btsmc_ros into it (a wheel, as a user's
# pip install would: an editable install leaves out data_files), so that
#   - its executables are on .venv/bin and under .venv/lib/btsmc_ros/ (where `ros2 run` looks),
#   - the ament index entry is under .venv/share/ (AMENT_PREFIX_PATH=.venv finds it).
# A re-run on a ready venv only compares a stamp (requirements and sources): well under a
# second; a changed source re-installs the package alone in a few seconds.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${BTSMC_VENV:-$root/.venv}"
py="${PYTHON:-python3}"

stamp_of() {
  cat "$root/requirements.txt" "$root/setup.py" "$root/setup.cfg" "$root/package.xml" \
    | sha256sum | cut -d' ' -f1
  # The install is a copy: any change to the package's sources or presets redoes it.
  (cd "$root" && find btsmc_ros config resource -type f \( -name '*.py' -o -name '*.yaml' -o -name '*.json' \
    -o -path 'resource/*' \) | sort | xargs sha256sum) | sha256sum | cut -d' ' -f1
}
want="$(stamp_of)"
ready() { [ -x "$venv/bin/python" ] && [ "$(cat "$venv/.btsmc_stamp" 2>/dev/null)" = "$want" ]; }
ready && exit 0
# Two scripts started at once on a stale venv (the tests start node sets side by side)
# would build the wheel in the same build/ directory: the second waits for the first.
if command -v flock >/dev/null; then
  exec 9>"$root/.setup.lock"
  flock 9
  ready && exit 0
fi

echo "setup: preparing $venv" >&2
[ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
  -r "$root/requirements.txt" 2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
rm -rf "$root/build/lib_wrappers"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
  --no-build-isolation --force-reinstall "$root" 2> >(grep -v "is ignored: it is neither" >&2)
rm -rf "$root"/*.egg-info "$root/build"
"$venv/bin/python" -c "import rclpy, numpy, mcap, rosbags, btsmc_ros.core.params as p; p.config_dir()"
echo "$want" > "$venv/.btsmc_stamp"
echo "setup: ready ($venv)" >&2
