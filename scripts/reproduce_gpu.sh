#!/usr/bin/env bash
# The paper's full schedule on a GPU: sfDA6-IQN and sfDA7-IQN, 20,000 episodes each, one env,
# one batch-32 update per learner per env step (replay ratio 32), seeds 0..SEEDS-1; each run
# trained, exported to models/gpu/, and evaluated greedy and with the loop guard over four
# evaluation seeds. Resumable: rerun the same command after an interruption.
#   scripts/reproduce_gpu.sh [SEEDS=3] [DEVICE=cuda]       (make venv first)
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS=${SEEDS:-3}
DEVICE=${DEVICE:-cuda}
PY=${PY:-.venv/bin/python}
for seed in $(seq 0 $((SEEDS - 1))); do
  for kind in sfda6 sfda7; do
    name=${kind}_paper_s${seed}
    "$PY" -m sfda_ros.training.reproduce --config "config/train/${kind}_iqn.yaml" \
      --device "$DEVICE" --set train.n_envs=1 --set learner.updates_per_step=1 \
      --set "train.seed=${seed}" --run-dir "runs/${name}" --export "models/gpu/${name}.pt" \
      --out "runs/${name}/eval" --loop-guard --no-progress "$@"
  done
done
