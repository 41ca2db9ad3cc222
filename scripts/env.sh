# Sourced by the set-up scripts: use an offline drake_models copy when there is one, in
# ../shared/drake_models beside the checkout or, for a clone made elsewhere (e.g. in /tmp),
# beside the local repository it was cloned from (its origin).
_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ -z "${DRAKE_MODELS_DIR:-}" ]; then
  for _base in "$_root" "$(git -C "$_root" remote get-url origin 2>/dev/null || true)"; do
    if [ -n "$_base" ] && [ -d "$_base/../shared/drake_models" ]; then
      export DRAKE_MODELS_DIR="$(cd "$_base/../shared/drake_models" && pwd)"
      break
    fi
  done
fi
