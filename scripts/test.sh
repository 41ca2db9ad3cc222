#!/usr/bin/env bash
# Sets up the environment if needed, then runs the whole test suite, its files spread over the
# machine's cores (pytest-xdist; TEST_WORKERS=N sets how many processes, 0 runs in this one).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/bootstrap.sh"
source "$root/scripts/env.sh"
cd "$root"
exec "$root/.venv/bin/python" -m pytest -n "${TEST_WORKERS:-auto}" --dist loadfile "$@"
