#!/usr/bin/env bash
# Regenerates models/eval/team_sizes.md: the N-independent fleet policy with teams of 2, 3, 4
# and 6 agents against the N = 4 users' policy (which can only play N = 4) and the scripted
# greedy policy, on the `random` scenario (each agent draws one of the paper's five DCs per
# episode), loop guard on, evaluation seeds 2 and 3, 10 episodes each. docs/FLEET.md quotes it.
#   scripts/evaluate_team_sizes.sh [FLEET_MODEL] [N4_MODEL]     (make venv first)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
fleet=${1:-models/sfda7_fleet.pt}
n4=${2:-models/sfda7_rich.pt}
out=models/eval/team_sizes
mkdir -p "$out"
for seed in 2 3; do
  for n in 2 3 4 6; do
    "$PY" -m sfda_ros.training.evaluate --checkpoint "$fleet" --scenario random --n-agents "$n" \
      --episodes 10 --seed "$seed" --loop-guard --loop-memory 8 \
      --json "$out/fleet_n${n}_s${seed}.json" > /dev/null
    "$PY" -m sfda_ros.training.evaluate --policy greedy --scenario random --n-agents "$n" \
      --episodes 10 --seed "$seed" --json "$out/greedy_n${n}_s${seed}.json" > /dev/null
  done
  "$PY" -m sfda_ros.training.evaluate --checkpoint "$n4" --scenario random --episodes 10 \
    --seed "$seed" --loop-guard --loop-memory 8 --json "$out/n4_n4_s${seed}.json" > /dev/null
done
"$PY" - "$out" "$fleet" "$n4" <<'PY'
import glob, json, os, sys
import numpy as np
out, fleet, n4 = sys.argv[1:]
rows = []
for who, label in (('fleet', os.path.basename(fleet)), ('n4', os.path.basename(n4)),
                   ('greedy', 'scripted greedy (full state)')):
    for n in (2, 3, 4, 6):
        files = sorted(glob.glob(os.path.join(out, f'{who}_n{n}_s*.json')))
        if not files:
            continue
        per_seed = [json.load(open(f))['results'][0] for f in files]
        def stat(key):
            v = np.array([r[key] for r in per_seed], dtype=float)
            return f'{v.mean():.1f} ± {v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0:.1f}'
        # share of the team's collections inside the collector's own DC (DCs drawn per
        # episode, `entire` among them, so this mixes instructed and free agents)
        in_dc = np.mean([sum(a['objects_in_dc'] for a in r['agents']) /
                         max(1e-9, sum(a['objects'] for a in r['agents'])) for r in per_seed])
        rows.append(f'| {label} | {n} | {len(files)} x 10 | {stat("objects_mean")} | '
                    f'{stat("reward_mean")} | {in_dc:.3f} |')
with open(os.path.join(out, '..', 'team_sizes.md'), 'w') as stream:
    stream.write('| policy | agents | seeds x episodes | objects / episode | reward / episode '
                 '| collections in own DC |\n|---|---|---|---|---|---|\n')
    stream.write('\n'.join(rows) + '\n')
print(open(os.path.join(out, '..', 'team_sizes.md')).read())
PY
