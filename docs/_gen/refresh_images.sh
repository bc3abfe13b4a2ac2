#!/usr/bin/env bash
# Regenerate the figures and the comparison table that README.md and docs/ show, on the
# current default preset (WristParams()), and copy them into docs/img/.
#   bash docs/_gen/refresh_images.sh            # ~17 min on a 2-core CPU
# Afterwards update the "default preset at commit ..." captions (README "Main results",
# docs/model.md, docs/controllers.md, docs/training.md) and the README's nominal table
# (the first table of docs/img/table2.md).
set -euo pipefail
cd "$(dirname "$0")/../.."
tmp=$(mktemp -d)
softwrist reproduce --out "$tmp" --stages model,compare,sweep,figures
softwrist reproduce --quick --out "$tmp/quick" --stages lm,figures
# the identification figure at the notebook's quick size (the full size takes ~20 min)
softwrist figs --quick --only 06_identification --out "$tmp/quick"
cp "$tmp"/wrist_shapes.png "$tmp"/open_loop_step.png "$tmp"/step_response.png "$tmp"/table2.md docs/img/
# the larger figures are 90-170 KB as matplotlib writes them: a 128-colour palette keeps each
# near a third of that
for f in "$tmp/quick/training_lm_pid.png" "$tmp/model_motions.png" "$tmp/stiffness_sweep.png" \
    "$tmp/quick/identify_hil.png"; do
    python - "$f" "docs/img/$(basename "$f")" <<'PY'
import sys

from PIL import Image

Image.open(sys.argv[1]).convert("RGB").quantize(colors=128).save(sys.argv[2], optimize=True)
PY
done
ls -l docs/img/
echo "preset: $(python -c 'import softwrist._params as p; print(p.DEFAULT_PRESET)'), commit $(git rev-parse --short HEAD)"
