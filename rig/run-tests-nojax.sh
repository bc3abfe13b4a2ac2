#!/usr/bin/env bash
# Run the rig package's tests in a virtual environment that holds no JAX and no softwrist:
# proof that softwrist_rig stands alone (issue 8, "The rig stands alone").
#
#   rig/run-tests-nojax.sh [VENV_DIR] [extra pytest args...]
#
# VENV_DIR defaults to .rig-venv (relative to the repository root). The venv is created if
# missing; the rig package is installed editable with its `test` extra from rig/pyproject.toml.
# Tests marked slow are deselected; firmware tests skip themselves when simavr/avr-gcc are absent.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"
venv="${1:-.rig-venv}"
shift || true
cd "$repo"
unset PYTHONPATH  # only what the venv holds may be importable

python="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
venv="$(cd "$venv" && pwd)"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet -e "$repo/rig[test]"

# Run from rig/ so neither the repository root (softwrist/) nor its conftest is on the path.
cd "$repo/rig"
# (checked from rig/, where the repository's softwrist/ folder is not on the path)
# Fail loudly if JAX or softwrist leaked into this environment.
"$venv/bin/python" - <<'PY'
import importlib.util, sys
leaked = [m for m in ("jax", "jaxlib", "equinox", "softwrist") if importlib.util.find_spec(m)]
if leaked:
    sys.exit(f"run-tests-nojax: the venv must not contain {', '.join(leaked)}")
PY

exec "$venv/bin/python" -m pytest tests -m "not slow" "$@"
