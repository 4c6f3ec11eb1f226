"""The product figures: a policy as the node plays it, beside the scripts that see what it sees.

    compare --checkpoint models/sfda7_teacher.pt [--seeds 101 102 103 104]
            [--scenario paper_biased ...] [--episodes-per-seed 16] [--map MAP ...]
            [--cell-size M] [--out FILE.md] [--json F]

For every scenario (default: the paper's and the users' families) and every held-out seed, one
rollout per player; each player's figures are the mean +- standard error over the seeds:
- `default`: the checkpoint with the policy node's default execution (core.guards.NODE_EXECUTION:
  loop guard, DC guard on) - what `ros2 launch sfda_ros sfda.launch.py` runs;
- `default, gap guard off` (or `on`, whichever the default is not): the measurement behind
  gap_guard's default;
- `network alone`: the loop guard only, no area guard (what the network itself does);
- `local_adc_greedy`: the script with the network's information (core.baselines);
- `local_adc_scout`: the same information, the better explorer (core.baselines);
- `adc_greedy`: the full-state script (the teacher);
- `local_adc_team_scout` (played only when named in --players): the scout in a team, which
  also reads its teammates' positions (core.baselines; the teacher of `model.memory: team`).
Two diagnostic players, played only when named in --players, split a gap between the network
and `local_adc_scout` into where it lies: `scout in view, network exploring` takes the scout's
move where an object of the agent's area is in its view and the network's (alone) elsewhere;
`network in view, scout exploring` the other way round. Both run every step (each keeps its
memory); the network's loop guard sees the moves the network chose.
Every scenario plays ceil(episodes_per_seed / cases) episodes per case and seed, so each seed
weighs alike. Printed: reward per episode, instructed agents' compliance (share of their
collections inside their DC) and the uninstructed agents' share in the open area.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys

import numpy as np
import torch

from sfda_ros.core.checkpoint import build_net, CheckpointError, load_checkpoint
from sfda_ros.core.dc import DCError, load_scenario
from sfda_ros.core.guards import Execution, NODE_EXECUTION
from sfda_ros.core.world import load_world, WorldError
from sfda_ros.training.evaluate import (evaluate_scenario, network_policy, scripted_policy,
                                        summarize)

FAMILIES = ('paper_biased', 'pattern1', 'pattern2', 'exp2', 'quadrants', 'three_quadrants',
            'rects')
HELD_OUT_SEEDS = (101, 102, 103, 104)
NETWORK_ALONE = dataclasses.replace(NODE_EXECUTION, dc_guard=False, gap_guard=False)
OTHER_GAP = f"default, gap guard {'off' if NODE_EXECUTION.gap_guard else 'on'}"
PLAYERS = ('default', OTHER_GAP, 'network alone', 'local_adc_greedy', 'local_adc_scout',
           'adc_greedy')
MORE_PLAYERS = ('local_adc_team_scout',)
"""Players `--players` may name beside the default ones."""
SPLIT_PLAYERS = {'scout in view, network exploring': True,
                 'network in view, scout exploring': False}
"""Diagnostic player -> whether the scout moves where an object of the area is in view."""


def network_player(net, config, execution: Execution, seed: int):
    return network_policy(net, config, seed, execution=execution)


def split_player(scout_in_view: bool, net, config, seed: int):
    """A SPLIT_PLAYERS act function: the network alone and local_adc_scout both decide every
    step; the scout's move is taken where it sees an object of the agent's area if
    scout_in_view, and where it does not otherwise."""
    from sfda_ros.core.baselines import LocalScriptedPolicy
    network = network_player(net, config, NETWORK_ALONE, seed)
    scout = LocalScriptedPolicy('local_adc_scout', seed, config.game.view_size)

    def act_fn(game):
        if game.t == 0:
            scout.reset()
        mine = network(game)
        cost, sees_object = scout.plan(game.walls, game.objects, game.positions, game.dcs,
                                       game.adcs)
        scouts = scout.choose(cost)
        return np.where(sees_object == scout_in_view, scouts, mine)
    return act_fn


def act_fn(player: str, net, config, seed: int):
    """The rollout act function of one player (module docstring)."""
    if player in SPLIT_PLAYERS:
        return split_player(SPLIT_PLAYERS[player], net, config, seed)
    if player == 'default':
        return network_player(net, config, NODE_EXECUTION, seed)
    if player == OTHER_GAP:
        return network_player(net, config, dataclasses.replace(
            NODE_EXECUTION, gap_guard=not NODE_EXECUTION.gap_guard), seed)
    if player == 'network alone':
        return network_player(net, config, NETWORK_ALONE, seed)
    return scripted_policy(player, seed)


def run(net, config, players, scenarios, seeds, episodes_per_seed: int, n_envs: int = 16,
        maps=()):
    """{scenario: {player: [summarize() record per seed]}}; with `maps` (map names, for a
    map-independent checkpoint) every scenario on every map, keyed '<scenario> on <map>'."""
    if maps:
        out = {}
        for name in maps:
            on_map = dataclasses.replace(config, game=dataclasses.replace(config.game,
                                                                          map=name))
            part = run(net, on_map, players, scenarios, seeds, episodes_per_seed, n_envs)
            out.update({f'{scenario} on {name}': v for scenario, v in part.items()})
        return out
    game = config.game
    world = load_world(game.map, game.cell_size)
    out = {}
    for scenario in scenarios:
        cases = len(load_scenario(scenario, world.shape, game.n_agents).cases) or 1
        episodes = max(1, math.ceil(episodes_per_seed / cases))
        out[scenario] = {}
        for player in players:
            records = []
            for seed in seeds:
                _, stats, parts = evaluate_scenario(world, game, scenario,
                                                    act_fn(player, net, config, seed),
                                                    episodes, seed, n_envs)
                records.append(summarize(scenario, stats, parts))
            out[scenario][player] = records
    return out


def mean_se(values):
    values = [v for v in values if v is not None]
    if not values:
        return None, None
    values = np.asarray(values, dtype=float)
    se = values.std(ddof=1) / math.sqrt(len(values)) if len(values) > 1 else 0.0
    return float(values.mean()), float(se)


def table(results: dict) -> str:
    """Markdown: one table per scenario, a row per player."""
    lines = []
    for scenario, players in results.items():
        episodes = players[next(iter(players))][0]['episodes']
        seeds = len(players[next(iter(players))])
        lines += [f'**{scenario}** ({seeds} seeds x {episodes} episodes)', '',
                  '| player | reward / episode | objects / episode | instructed in DC | '
                  'free agent in the open area |', '|---|---|---|---|---|']
        for player, records in players.items():
            cells = []
            for key, digits in (('reward_mean', 1), ('objects_mean', 1),
                                ('instructed_compliance', 3),
                                ('uninstructed_outside_share', 3)):
                mean, se = mean_se([r[key] for r in records])
                cells.append('-' if mean is None else f'{mean:.{digits}f} ± {se:.{digits}f}')
            lines.append(f'| {player} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='compare', description=__doc__.split('\n')[0])
    parser.add_argument('--checkpoint', required=True)
    parser.add_argument('--scenario', action='append', default=None,
                        help=f'repeatable (default: {", ".join(FAMILIES)})')
    parser.add_argument('--seeds', type=int, nargs='+', default=list(HELD_OUT_SEEDS))
    parser.add_argument('--players', nargs='+', default=list(PLAYERS),
                        choices=PLAYERS + MORE_PLAYERS + tuple(SPLIT_PLAYERS))
    parser.add_argument('--episodes-per-seed', type=int, default=16)
    parser.add_argument('--n-envs', type=int, default=16)
    parser.add_argument('--map', action='append', default=None,
                        help="play on this map instead of the checkpoint's (repeatable; a "
                             'map-independent checkpoint plays any, e.g. procedural/1000)')
    parser.add_argument('--cell-size', type=float, default=None,
                        help='metres per game cell of the map_server maps of --map')
    parser.add_argument('--out', help='write the markdown tables here as well')
    parser.add_argument('--json', help='write every record here')
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        data = load_checkpoint(args.checkpoint)
        net = build_net(data, args.checkpoint)
        config = data['config_object']
        if args.cell_size is not None:
            config = dataclasses.replace(config, game=dataclasses.replace(
                config.game, cell_size=args.cell_size))
        results = run(net, config, args.players, args.scenario or FAMILIES,
                      args.seeds, args.episodes_per_seed, args.n_envs, args.map or ())
    except (CheckpointError, DCError, WorldError, FileNotFoundError) as exc:
        print(f'compare: {exc}', file=sys.stderr)
        return 2
    text = table(results)
    print(text)
    for path, body in ((args.out, text), (args.json, json.dumps(results, indent=1))):
        if path:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            with open(path, 'w', encoding='utf-8') as stream:
                stream.write(body + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
