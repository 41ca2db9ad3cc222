#!/usr/bin/env bash
# Sets up the environment if needed, then runs the whole test suite.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/bootstrap.sh"
source "$root/scripts/env.sh"
cd "$root"
exec "$root/.venv/bin/python" -m pytest "$@"
