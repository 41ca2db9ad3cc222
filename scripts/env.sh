# Sourced by the set-up scripts: use an offline drake_models copy beside the checkout when present.
_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ -z "${DRAKE_MODELS_DIR:-}" ] && [ -d "$_root/../shared/drake_models" ]; then
  export DRAKE_MODELS_DIR="$(cd "$_root/../shared/drake_models" && pwd)"
fi
