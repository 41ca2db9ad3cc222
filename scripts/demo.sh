#!/usr/bin/env bash
# Sets up the environment if needed, then runs the main demo (a 10-object Panda pick-and-place).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/bootstrap.sh"
source "$root/scripts/env.sh"
cd "$root"
exec "$root/.venv/bin/drake-pickplace" demo "$@"
