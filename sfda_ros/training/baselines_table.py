"""The scripted baselines on the paper's execution scenarios, as a markdown table.

    baselines --episodes 20 --out docs/BASELINES.md
    (or: python -m sfda_ros.training.baselines_table ...)
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from sfda_ros.core.baselines import SCRIPTED_POLICIES
from sfda_ros.core.config import GameConfig
from sfda_ros.core.dc import load_scenario
from sfda_ros.core.rollout import RolloutStats, run_episodes
from sfda_ros.core.world import load_world
from sfda_ros.training.evaluate import scripted_policy

SCENARIOS = ('paper_biased', 'pattern1', 'pattern2', 'exp2')


def evaluate_scripted(name: str, scenario: str, episodes: int, seed: int) -> RolloutStats:
    """Pool `episodes` episodes of every case of `scenario` played by policy `name`."""
    config = GameConfig()
    world = load_world(config.map, config.cell_size)
    cases = load_scenario(scenario, world.shape, config.n_agents).cases
    return RolloutStats.concatenate([
        run_episodes(world, config, case.dcs, scripted_policy(name, seed + k), episodes, seed,
                     schedule=case.schedule)
        for k, case in enumerate(cases)])


def table(episodes: int, seed: int) -> str:
    lines = ['| policy | scenario | episodes | objects / episode | reward / episode | '
             'compliance of instructed agents |', '|---|---|---|---|---|---|']
    for name in SCRIPTED_POLICIES:
        for scenario in SCENARIOS:
            stats = evaluate_scripted(name, scenario, episodes, seed)
            n_cases = len(stats.team_objects) // episodes
            lines.append(
                f'| {name} | {scenario}{f" ({n_cases} cases)" if n_cases > 1 else ""} | '
                f'{len(stats.team_objects)} | '
                f'{stats.team_objects.mean():.1f} ± {stats.team_objects.std():.1f} | '
                f'{stats.team_reward.mean():.1f} ± {stats.team_reward.std():.1f} | '
                f'{_instructed_compliance(stats, scenario):.3f} |')
    return '\n'.join(lines)


def _instructed_compliance(stats: RolloutStats, scenario: str) -> float:
    """Share of the collections of agents with a non-entire DC that fell inside their DC."""
    config = GameConfig()
    world = load_world(config.map, config.cell_size)
    cases = load_scenario(scenario, world.shape, config.n_agents).cases
    episodes = len(stats.team_objects) // len(cases)
    instructed = np.concatenate([np.broadcast_to(
        [name != 'entire' for name in case.dc_names], (episodes, config.n_agents))
        for case in cases])
    total = stats.agent_objects[instructed].sum()
    return float(stats.agent_in_dc[instructed].sum() / total) if total else float('nan')


POLICIES_EXPLAINED = """\
What each script sees and does (`sfda_ros/core/baselines.py`):
- `random`: a uniformly random move.
- `greedy`, `adc_greedy` (full state: every object): a shortest path to the nearest object of the
  agent's DC; `adc_greedy` sends an uninstructed agent (DC = the whole map) to the objects where
  its ADC is lowest. `adc_greedy` is the teacher of the imitation-trained policies.
- `local_greedy`, `local_adc_greedy` (the networks' information: the 7 x 7 view, the map, the
  agent's position, its DC, and the ADC for the `adc` one): the nearest object of its area in
  view, else a waypoint, the cell of its area seen least recently (nearest first), kept until
  reached.
- `local_scout`, `local_adc_scout` (the same information): the nearest object of its area in
  view, else the cell whose view promises the most new objects per step of travel (a cell
  refills with chance 1 - exp(-age / 100) since it was last seen), re-planned every step.
- `local_adc_team_scout` (the same, and every agent's position): `local_adc_scout` in a team.
  A cell counts as seen also when it was in a teammate's view where the agent's ADC is above 0
  (another agent's DC covers it), and an object of its area in view is left to a teammate in
  view that is strictly nearer to it and works it (its DC, or its open area if uninstructed).
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description='Scripted baselines on the paper scenarios.')
    parser.add_argument('--episodes', type=int, default=20, help='episodes per case')
    parser.add_argument('--seed', type=int, default=0, help='evaluation seed')
    parser.add_argument('--out', help='write the markdown table to this file as well')
    args = parser.parse_args(argv)
    body = table(args.episodes, args.seed)
    print(body)
    if args.out:
        with open(args.out, 'w', encoding='utf-8') as stream:
            stream.write(
                '# Scripted baselines\n\n'
                'Team objects and reward per episode (mean ± std over episodes) on the 49 x 25 '
                'map, N = 4, H = 200, 80 objects. paper_biased pools its 16 cases.\n'
                'Regenerate with `make baselines` (runs `baselines --episodes '
                f'{args.episodes} --seed {args.seed} --out docs/BASELINES.md`).\n\n'
                f'{body}\n\n{POLICIES_EXPLAINED}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
