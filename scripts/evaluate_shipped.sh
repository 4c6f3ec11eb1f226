#!/usr/bin/env bash
# Regenerates models/eval/: every shipped policy on the paper's scenarios (greedy and with the
# loop guard, 4 evaluation seeds x 10 episodes per case, heatmaps of the first seed) and on the
# users' DC shapes (quadrants, three quadrants + one free agent, rectangles; 5 episodes per
# case; greedy, loop guard, and loop guard + DC guard), and both with loop, DC and gap guard
# (models/eval/<model>_gap, 5 episodes per case). docs/REPRODUCTION.md quotes these summaries.
#   scripts/evaluate_shipped.sh [MODEL ...]      (default: every models/*.pt; make venv first)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
models=("$@")
if [ ${#models[@]} -eq 0 ]; then
  for f in models/*.pt; do models+=("$(basename "$f" .pt)"); done
fi
for m in "${models[@]}"; do
  "$PY" -m sfda_ros.training.reproduce --evaluate-only --export "models/$m.pt" \
    --out "models/eval/$m" --seeds 2 3 4 5 --loop-guard --heatmaps
  "$PY" -m sfda_ros.training.reproduce --evaluate-only --export "models/$m.pt" \
    --out "models/eval/${m}_shapes" --scenario quadrants --scenario three_quadrants \
    --scenario rects --episodes 5 --seeds 2 3 4 5 --loop-guard --dc-guard --heatmaps
  "$PY" -m sfda_ros.training.reproduce --evaluate-only --export "models/$m.pt" \
    --out "models/eval/${m}_gap" --scenario paper_biased --scenario pattern1 \
    --scenario pattern2 --scenario quadrants --scenario three_quadrants --scenario rects \
    --episodes 5 --seeds 2 3 4 5 --gap-guard --no-greedy --heatmaps
done
