#!/usr/bin/env bash
# Creates (or refreshes) the project's virtual environment in .venv, idempotently.
#
# The dependencies (drake, torch, ...) live in one shared environment per set of requirements,
# kept in $DRAKE_PLANNING_ENV_CACHE (default ~/.cache/drake-learned-planning): the first
# checkout on a machine installs them there (a few minutes); every later checkout with the same
# pyproject.toml, constraints file and Python gets a thin .venv in seconds that holds only this
# checkout (editable) and reads the dependencies from the shared one.
# DRAKE_PLANNING_ENV_CACHE=none installs everything into .venv itself instead.
# `bootstrap.sh --shared-path` prints the shared environment this checkout would use, and exits.
# .venv is re-made only when pyproject.toml, the constraints file or the Python changed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
python="${PYTHON:-python3}"
constraints="${DRAKE_PLANNING_CONSTRAINTS:-$root/scripts/constraints-cpu.txt}"
venv="$root/.venv"
stamp="$venv/.installed"
want="$({ cat pyproject.toml "$constraints"; "$python" -c 'import sys; print(sys.version)'; } \
        | sha256sum | cut -c1-16)"
cache="${DRAKE_PLANNING_ENV_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/drake-learned-planning}"
deps="$cache/env-$want"
if [ "${1:-}" = "--shared-path" ]; then
  echo "$deps"
  exit 0
fi
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
pip_quiet=(--quiet --disable-pip-version-check)

if [ "$cache" = "none" ]; then
  echo "Setting up $venv (one-time; a few minutes) ..." >&2
  [ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
  "$venv/bin/python" -m pip install "${pip_quiet[@]}" --upgrade pip >&2
  "$venv/bin/python" -m pip install "${pip_quiet[@]}" -c "$constraints" -e ".[dev]" >&2
  echo "$want" > "$stamp"
  echo "Environment ready." >&2
  exit 0
fi

# The shared dependencies: built once under a lock (where flock exists), marked complete only
# at the end (an interrupted build is removed and made again).
mkdir -p "$cache"
exec 9> "$cache/.lock"
if command -v flock > /dev/null; then flock 9; fi
if [ ! -f "$deps/.complete" ]; then
  echo "Installing the dependencies into $deps (one-time per machine; a few minutes) ..." >&2
  rm -rf "$deps"
  "$python" -m venv "$deps"
  "$deps/bin/python" -m pip install "${pip_quiet[@]}" --upgrade pip >&2
  # The project's own requirements: install the checkout, then take the checkout away again.
  "$deps/bin/python" -m pip install "${pip_quiet[@]}" -c "$constraints" -e ".[dev]" >&2
  "$deps/bin/python" -m pip uninstall "${pip_quiet[@]}" -y drake-learned-planning >&2
  touch "$deps/.complete"
fi
exec 9>&-

# The thin .venv: this checkout, editable, over the shared dependencies.
echo "Setting up $venv over $deps ..." >&2
"$python" -m venv --clear --without-pip "$venv"
site="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_path("purelib"))')"
deps_site="$("$deps/bin/python" -c 'import sysconfig; print(sysconfig.get_path("purelib"))')"
# addsitedir also runs the shared folder's own .pth files.
echo "import site; site.addsitedir('$deps_site')" > "$site/shared_dependencies.pth"
PYTHONWARNINGS=ignore "$venv/bin/python" -m pip install "${pip_quiet[@]}" --no-deps --no-build-isolation --no-index \
  -e . >&2
# The dependencies' commands (pytest, ruff, jupyter, ...), run by this environment's Python.
for launcher in "$deps"/bin/*; do
  name="$(basename "$launcher")"
  if [ -e "$venv/bin/$name" ] || [ ! -f "$launcher" ] || [ -L "$launcher" ]; then
    continue
  fi
  if [ "$(head -c 4 "$launcher" | tr -d '\0')" = $'\x7fELF' ]; then
    # A compiled command (ruff): a link runs it as it is.
    ln -s "$launcher" "$venv/bin/$name"
  elif head -n 1 "$launcher" | grep -q "^#!$deps/bin/python"; then
    { echo "#!$venv/bin/python"; tail -n +2 "$launcher"; } > "$venv/bin/$name"
    chmod +x "$venv/bin/$name"
  fi
done
echo "$want" > "$stamp"
echo "Environment ready." >&2
