#!/usr/bin/env bash
# The test command: sets up (or reuses) .venv, then runs the whole suite, linters included.
# Extra arguments go to pytest, e.g. scripts/test.sh -k observer
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
cd "$root"
exec "$root/.venv/bin/python" -m pytest -q -p no:cacheprovider "$@"
