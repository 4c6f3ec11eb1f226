#!/usr/bin/env bash
# Regenerates the figures of docs/REPRODUCTION.md §10 and the README's tables: the shipped
# users' policy as the policy node plays it, beside the network alone and the scripts, on every
# scenario family over the held-out seeds 101-104 (models/eval/sfda7_teacher/), and the same
# defaults through the real nodes (bringup). Two processes; make build first.
#   scripts/evaluate_teacher.sh [MODEL]            (default models/sfda7_teacher.pt)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
model=${1:-models/sfda7_teacher.pt}
out=models/eval/sfda7_teacher
mkdir -p "$out"
"$PY" -m sfda_ros.training.compare --checkpoint "$model" --scenario paper_biased \
  --scenario three_quadrants --json "$out/compare_a.json" --out "$out/compare_a.md" &
"$PY" -m sfda_ros.training.compare --checkpoint "$model" --scenario pattern1 \
  --scenario pattern2 --scenario exp2 --scenario quadrants --scenario rects \
  --json "$out/compare_b.json" --out "$out/compare_b.md"
wait
cat "$out/compare_a.md" "$out/compare_b.md" > "$out/compare.md"
# The README's animation: the node's defaults on three quadrant DCs and one free agent.
"$PY" -m sfda_ros.training.evaluate --checkpoint "$model" --node-defaults \
  --scenario three_quadrants --episodes 1 --seed 101 --gif docs/media --gif-cases 1
rm "$out/compare_a.md" "$out/compare_b.md"
# shellcheck disable=SC1091
set +u   # colcon's setup.bash reads unset variables
source .venv/bin/activate && source install/setup.bash
set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-77}
"$PY" scripts/product_through_nodes.py --episodes 2 --out runs/product | tee "$out/through_nodes.txt"
