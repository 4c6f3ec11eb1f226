#!/usr/bin/env python3
"""The shipped defaults through the real nodes: does the team keep the product's promise?

    scripts/product_through_nodes.py [--episodes 2] [--out runs/product]
    (make build first; uses install/ and .venv like `make demo`)

For every case of quadrants, three_quadrants, rects and pattern2, `bringup --compose` with no
policy options (the shipped policy, the node's default execution) plays `--episodes` episodes;
from each episodes.json it pools the instructed agents' collections (share inside their DC)
and the uninstructed agents' (share in the open area: no other agent's DC there). Prints one
line per scenario and the pooled totals.
"""

import argparse
import json
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from sfda_ros.core.dc import aggregate_adc, load_scenario  # noqa: E402
from sfda_ros.core.world import load_world  # noqa: E402

SCENARIOS = ('quadrants', 'three_quadrants', 'rects', 'pattern2')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--episodes', type=int, default=2)
    parser.add_argument('--out', default=os.path.join(ROOT, 'runs', 'product'))
    args = parser.parse_args()
    world = load_world('central_room')
    bringup = os.path.join(ROOT, 'install', 'sfda_ros', 'lib', 'sfda_ros', 'bringup')
    totals = np.zeros(4, dtype=np.int64)   # instructed in DC, instructed, free open, free
    for scenario in SCENARIOS:
        counts = np.zeros(4, dtype=np.int64)
        cases = load_scenario(scenario, world.shape, 4).cases
        for k, case in enumerate(cases):
            out = os.path.join(args.out, f'{scenario}_{k}')
            done = subprocess.run([bringup, '--scenario', scenario, '--case', str(k),
                                   '--episodes', str(args.episodes), '--compose',
                                   '--out', out], capture_output=True, text=True)
            if done.returncode != 0:
                print(done.stdout + done.stderr, file=sys.stderr)
                return 1
            dcs = np.asarray(case.dcs, dtype=bool)
            adcs = aggregate_adc(dcs)
            free = dcs.reshape(4, -1).all(axis=1)
            with open(os.path.join(out, 'episodes.json'), encoding='utf-8') as stream:
                episodes = json.load(stream)
            for episode in episodes:
                for agent, x, y, in_dc, _step in episode['collections']:
                    if free[agent]:
                        if (adcs[agent] == 0).any():
                            counts[2] += int(adcs[agent][x, y] == 0)
                            counts[3] += 1
                    else:
                        counts[0] += int(bool(in_dc))
                        counts[1] += 1
        totals += counts
        print(f'{scenario}: instructed in DC {counts[0]}/{counts[1]} = '
              f'{counts[0] / max(1, counts[1]):.3f}; free agent in the open area '
              f'{counts[2]}/{counts[3]} = {counts[2] / max(1, counts[3]):.3f}', flush=True)
    print(f'all: instructed in DC {totals[0] / max(1, totals[1]):.3f} ({totals[1]} collections), '
          f'free agent in the open area {totals[2] / max(1, totals[3]):.3f} ({totals[3]})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
