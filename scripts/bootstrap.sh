#!/usr/bin/env bash
# Creates (or refreshes) the project's virtual environment in .venv, idempotently.
# Re-installs only when pyproject.toml or the constraints file changed since the last run.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
python="${PYTHON:-python3}"
constraints="${DRAKE_PLANNING_CONSTRAINTS:-$root/scripts/constraints-cpu.txt}"
venv="$root/.venv"
stamp="$venv/.installed"
want="$(cat pyproject.toml "$constraints" | sha256sum | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
echo "Setting up $venv (one-time; a few minutes) ..." >&2
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip >&2
"$venv/bin/python" -m pip install --quiet -c "$constraints" -e ".[dev]" >&2
echo "$want" > "$stamp"
echo "Environment ready." >&2
