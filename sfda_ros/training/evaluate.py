"""Evaluate a checkpoint (greedy) or a scripted policy on DC scenarios; plot learning curves.

    evaluate --checkpoint PATH | --policy random|greedy|adc_greedy|local_greedy|local_adc_greedy|
                                          local_scout|local_adc_scout
             --scenario paper_biased|pattern1|pattern2|exp2|FILE.yaml [--scenario ...]
             [--episodes N] [--seed S] [--json PATH] [--heatmaps DIR] [--map NAME]
             [--epsilon E] [--zero-adc]
    evaluate plot-curves RUN_DIR [RUN_DIR ...] [--out PNG] [--smoothing 0.99]
                         [--metric objects|reward|objects_in_dc|collisions ...]

Prints a markdown table: per scenario the team objects and reward per episode (mean +- std),
and per agent its objects per episode and its DC compliance (the share of its collections
inside its own DC). A scenario with several cases (paper_biased: 16) pools their episodes.
--heatmaps writes one PNG per scenario with each agent's collection heatmap (paper Figs. 11-15).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import sys

import numpy as np
import torch

from sfda_ros.core.agent import act
from sfda_ros.core.animation import check_writable_folder, EpisodeRecorder, OutputError, save_gif
from sfda_ros.core.baselines import SCRIPTED_POLICIES
from sfda_ros.core.checkpoint import build_net, CheckpointError, fit_team, load_checkpoint
from sfda_ros.core.config import ConfigError, GameConfig, load_config
from sfda_ros.core.dc import aggregate_adc, DCError, load_scenario
from sfda_ros.core.game import GameError
from sfda_ros.core.guards import (Execution, Guards, LOOP_MEMORY_AUTO, NODE_EXECUTION,
                                  PAPER_EXECUTION)
from sfda_ros.core.model import Planes
from sfda_ros.core.observation import make_memory
from sfda_ros.core.plots import save_heatmaps
from sfda_ros.core.replay import PlaneTable
from sfda_ros.core.rollout import RolloutStats, run_episodes
from sfda_ros.core.world import load_world, WorldError


def network_policy(net, config, seed: int, device='cpu', epsilon: float = 0.0,
                   zero_adc: bool = False, execution: Execution = PAPER_EXECUTION):
    """A rollout act function: greedy over the mean of K quantile samples (or epsilon-greedy,
    as DQN evaluations with a small eps_test, when epsilon > 0). zero_adc feeds an sfDA7
    network all-zero ADCs (an ablation: what it does without knowing the others' DCs).
    execution: the loop and area guards (core.guards.Execution; default the paper's pure
    greedy), its loop memory resolved for this network here (Execution.for_network) if the
    caller has not."""
    generator = torch.Generator(device=device)
    generator.manual_seed(seed)
    rng = np.random.default_rng(seed)
    dc_table = adc_table = None             # on the map of the game played (any map for a
    #                                         map-independent network)
    k = config.learner.n_action_quantiles
    execution = execution.for_network(net.has_memory)
    guards = None
    seen = None

    def act_fn(game):
        nonlocal guards, seen, dc_table, adc_table
        if dc_table is None or dc_table.shape != tuple(game.world.shape):
            dc_table, adc_table = PlaneTable(game.world.shape), PlaneTable(game.world.shape)
        if guards is None or game.t == 0:         # a new game (run_episodes plays one at a time)
            guards = Guards(execution, *game.positions.shape[:2], game.walls)
        avoid = guards.avoid(game.positions, game.dcs, game.adcs, game.objects) \
            if guards.active else None
        memory = None
        if net.has_memory:
            if seen is None or game.t == 0:
                seen = make_memory(net.config.memory, *game.positions.shape[:2],
                                   game.world.shape, game.config.view_size)
            seen.update(game.positions, game.positions, game.adcs)
            memory = seen.planes(net.config.memory_decay)
        obs = game.observe()
        dc_ids = dc_table.ids(game.dcs)                 # DCs may change between calls
        dc = Planes(dc_table.tensor(device), dc_ids)
        adc = None
        if net.kind == 'sfda7':
            adc_ids = adc_table.ids(np.zeros_like(game.adcs) if zero_adc else game.adcs)
            adc = Planes(adc_table.tensor(device), adc_ids)
        actions = act(net, obs.local_view, obs.positions, dc, adc, epsilon, k, rng, generator,
                      device, avoid, memory, game.walls if net.has_map else None)
        guards.record(actions)
        return actions
    return act_fn


def scripted_policy(name: str, seed: int):
    """A rollout act function of a scripted policy (baselines.SCRIPTED_POLICIES); the local
    scripts' memory starts afresh with every game (run_episodes plays one at a time)."""
    from sfda_ros.core.baselines import make_scripted_policy
    policy = make_scripted_policy(name, seed)

    def act_fn(game):
        if game.t == 0:
            policy.reset()
        return policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    return act_fn


def evaluate_scenario(world, game_config: GameConfig, scenario_name: str, act_fn,
                      episodes: int, seed: int, n_envs: int | None = None,
                      recorder_for=None):
    """Pooled RolloutStats over the scenario's cases (each case gets `episodes` episodes).

    recorder_for(case_name): an EpisodeRecorder for that case (animations), or None."""
    scenario = load_scenario(scenario_name, world.shape, game_config.n_agents)
    cases = list(scenario.cases)
    if not cases:   # random scenario: one drawn case per episode
        rng = np.random.default_rng([seed, 7])
        parts = [run_episodes(world, game_config, scenario.draw(rng, world.shape,
                                                                game_config.n_agents).dcs,
                              act_fn, 1, seed=seed * 100003 + e,
                              recorder=recorder_for(f'draw{e}') if recorder_for else None)
                 for e in range(episodes)]
        return scenario, RolloutStats.concatenate(parts), []
    parts = []
    for case in cases:
        parts.append(run_episodes(world, game_config, case.dcs, act_fn, episodes, seed=seed,
                                  n_envs=n_envs, schedule=case.schedule,
                                  recorder=recorder_for(case.name) if recorder_for else None))
    return scenario, RolloutStats.concatenate(parts), list(zip(cases, parts))


def uninstructed_outside_share(case_parts) -> float | None:
    """Share of the uninstructed agents' collections made where no other agent's DC lies.

    An agent whose DC is the entire map is uninstructed; the cells outside every other agent's
    DC (its ADC is 0 there) are what the others leave open, the area the ADC is meant to send
    it to (paper Figs. 11-13). Pooled over the cases' heatmaps, with each case's first
    assignment (a schedule's later ones are not counted apart); None without such an agent or
    without an open area.
    """
    outside = total = 0
    for case, part in case_parts:
        dcs = np.asarray(case.dcs, dtype=bool)
        adcs = aggregate_adc(dcs)
        for i in np.flatnonzero(dcs.reshape(len(dcs), -1).all(axis=1)):
            if not (adcs[i] == 0).any():
                continue                   # the others' DCs cover the map (exp2): no open area
            outside += int(part.heatmaps[i][adcs[i] == 0].sum())
            total += int(part.heatmaps[i].sum())
    return outside / total if total else None


def instructed_compliance(case_parts) -> float | None:
    """Share of the instructed (not entire-DC) agents' collections inside their own DCs,
    pooled over the cases; None without such an agent or collection."""
    inside = total = 0
    for case, part in case_parts:
        dcs = np.asarray(case.dcs, dtype=bool)
        instructed = ~dcs.reshape(len(dcs), -1).all(axis=1)
        inside += int(part.agent_in_dc[:, instructed].sum())
        total += int(part.agent_objects[:, instructed].sum())
    return inside / total if total else None


def summarize(scenario_name: str, stats: RolloutStats, case_parts) -> dict:
    """The JSON record of one scenario."""
    episodes = len(stats.team_objects)
    compliance = stats.compliance
    agents = []
    for i in range(stats.agent_objects.shape[1]):
        agents.append({'agent': i,
                       'objects': float(stats.agent_objects[:, i].mean()),
                       'objects_in_dc': float(stats.agent_in_dc[:, i].mean()),
                       'collisions': float(stats.agent_collisions[:, i].mean()),
                       'wall_push_steps': float(stats.agent_wall_push_steps[:, i].mean()),
                       'cycle_steps': float(stats.agent_cycle_steps[:, i].mean()),
                       'compliance': None if math.isnan(compliance[i]) else
                       float(compliance[i])})
    return {
        'scenario': scenario_name,
        'episodes': episodes,
        'objects_mean': float(stats.team_objects.mean()),
        'objects_std': float(stats.team_objects.std()),
        'reward_mean': float(stats.team_reward.mean()),
        'reward_std': float(stats.team_reward.std()),
        'negative_reward_episodes': int((stats.team_reward < 0).sum()),
        'loop_steps_per_episode': float((stats.agent_wall_push_steps
                                         + stats.agent_cycle_steps).sum(axis=1).mean()),
        'agents': agents,
        'uninstructed_outside_share': uninstructed_outside_share(case_parts),
        'instructed_compliance': instructed_compliance(case_parts),
        'cases': [{'name': case.name, 'dcs': list(case.dc_names),
                   'objects_mean': float(part.team_objects.mean()),
                   'reward_mean': float(part.team_reward.mean())}
                  for case, part in case_parts],
    }


def _fmt(value) -> str:
    return '-' if value is None else f'{value:.3f}'


def markdown_table(policy: str, records: list[dict]) -> str:
    n = len(records[0]['agents']) if records else 0
    head = ('| policy | scenario | episodes | objects / episode | reward / episode | '
            'loop steps / episode | episodes with reward < 0 | '
            + ' | '.join(f'agent {i} objects (compliance)' for i in range(n)) + ' |')
    lines = [head, '|' + '---|' * (7 + n)]
    for r in records:
        agents = ' | '.join(f"{a['objects']:.1f} ({_fmt(a['compliance'])})" for a in r['agents'])
        lines.append(f"| {policy} | {r['scenario']} | {r['episodes']} | "
                     f"{r['objects_mean']:.1f} ± {r['objects_std']:.1f} | "
                     f"{r['reward_mean']:.1f} ± {r['reward_std']:.1f} | "
                     f"{r['loop_steps_per_episode']:.1f} | {r['negative_reward_episodes']} | "
                     f'{agents} |')
    shares = [(r['scenario'], r.get('uninstructed_outside_share')) for r in records]
    lines += ['', '| share | ' + ' | '.join(name for name, _ in shares) + ' |',
              '|' + '---|' * (len(shares) + 1),
              "| instructed agents' collections inside their DC | "
              + ' | '.join(_fmt(r.get('instructed_compliance')) for r in records) + ' |',
              "| uninstructed (entire-DC) agents' collections outside every other agent's "
              'DC | ' + ' | '.join(_fmt(share) for _, share in shares) + ' |']
    return '\n'.join(lines)


# ---------------------------------------------------------------- learning curves

def ema(values, smoothing: float = 0.99) -> np.ndarray:
    """Exponential moving average with debiasing (as TensorBoard): (E,) -> (E,)."""
    out = np.empty(len(values))
    acc, weight = 0.0, 0.0
    for i, v in enumerate(values):
        acc = smoothing * acc + (1 - smoothing) * float(v)
        weight = smoothing * weight + (1 - smoothing)
        out[i] = acc / weight
    return out


CURVE_METRICS = ('objects', 'reward', 'objects_in_dc', 'collisions', 'loss', 'agreement')
"""progress.csv columns plot-curves can draw (the team's per episode or round; `agreement`:
imitate runs only)."""


def read_curve(run_dir: str, metric: str = 'objects'):
    """(env steps (E,), metric (E,), label) from a run directory's progress.csv: one row per
    episode (`train`) or per round of episodes (`imitate`, its `episodes` column)."""
    path = os.path.join(run_dir, 'progress.csv')
    if not os.path.exists(path):
        raise FileNotFoundError(f'{path} does not exist (not a run directory?)')
    with open(path, newline='', encoding='utf-8') as stream:
        reader = csv.DictReader(stream)
        key = 'episode' if 'episode' in (reader.fieldnames or ()) else 'episodes'
        rows = sorted(reader, key=lambda r: int(r[key]))
    imitation = key == 'episodes'
    label = os.path.basename(os.path.normpath(run_dir))
    steps = 200
    config_path = os.path.join(run_dir, 'config.yaml')
    if os.path.exists(config_path):
        import yaml
        with open(config_path, encoding='utf-8') as stream:
            cfg = yaml.safe_load(stream)
        label = f"{cfg['model']['kind']}-{'imitate' if imitation else 'IQN'} ({label})"
        steps = cfg['game']['episode_steps']
    if rows and metric not in rows[0]:
        raise FileNotFoundError(f'{path} has no column {metric!r}')
    episodes = np.array([int(r[key]) for r in rows])
    values = np.array([float(r[metric]) for r in rows])
    return episodes * steps, values, label


def plot_curves(run_dirs: list[str], out: str, smoothing: float = 0.99,
                metrics: tuple[str, ...] = ('objects',)) -> str:
    """One panel per metric, one EMA curve per run; returns `out`."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(metrics), figsize=(6.4 * len(metrics), 4.0), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for run_dir in run_dirs:
            steps, values, label = read_curve(run_dir, metric)
            ax.plot(steps, ema(values, smoothing), label=label)
        ax.set_xlabel('environment steps')
        name = metric.replace('_', ' ').replace(' dc', ' DC')
        ax.set_ylabel(f'{name} per episode (EMA {smoothing})')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


# ---------------------------------------------------------------- command line

def plot_main(argv) -> int:
    parser = argparse.ArgumentParser(prog='evaluate plot-curves',
                                     description='EMA learning curves of run directories')
    parser.add_argument('run_dirs', nargs='+', metavar='RUN_DIR')
    parser.add_argument('--out', help='PNG path (default RUN_DIR/learning_curve.png)')
    parser.add_argument('--smoothing', type=float, default=0.99)
    parser.add_argument('--metric', action='append', choices=CURVE_METRICS,
                        help='what to draw, one panel each (repeatable; default objects)')
    args = parser.parse_args(argv)
    out = args.out or os.path.join(args.run_dirs[0], 'learning_curve.png')
    try:
        plot_curves(args.run_dirs, out, args.smoothing, tuple(args.metric or ('objects',)))
    except FileNotFoundError as exc:
        print(f'evaluate plot-curves: {exc}', file=sys.stderr)
        return 2
    print(out)
    return 0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == 'plot-curves':
        return plot_main(argv[1:])
    parser = argparse.ArgumentParser(prog='evaluate', description=__doc__.split('\n')[0])
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument('--checkpoint', help='a training checkpoint (.pt)')
    who.add_argument('--policy', choices=SCRIPTED_POLICIES,
                     help='a scripted baseline instead of a checkpoint (local_*: the '
                     "networks' information)")
    parser.add_argument('--scenario', action='append', default=None,
                        help='paper_biased, pattern1, pattern2, exp2, random or a YAML file '
                        '(repeatable; default paper_biased)')
    parser.add_argument('--episodes', type=int, default=10, help='episodes per scenario case')
    parser.add_argument('--seed', type=int, default=0, help='evaluation seed')
    parser.add_argument('--config', help='a training YAML whose game section the scripted '
                        'policies play (default: the paper game)')
    parser.add_argument('--map', help="map (default: the checkpoint's or config's, else "
                        'central_room)')
    parser.add_argument('--n-envs', type=int, default=None, help='episodes played together')
    parser.add_argument('--n-agents', type=int, default=None, metavar='N',
                        help="team size (default: the checkpoint's or config's); another size "
                             'than the trained one needs an N-independent checkpoint')
    parser.add_argument('--json', help='write the results as JSON here')
    parser.add_argument('--heatmaps', metavar='DIR', help='write per-agent heatmap PNGs here')
    parser.add_argument('--gif', metavar='DIR',
                        help='write an animation of the first episode of every case here '
                             '(DIR/<scenario>_<case>.gif)')
    parser.add_argument('--gif-steps', type=int, default=0, metavar='T',
                        help='animate the first T steps only (0: the whole episode)')
    parser.add_argument('--gif-cases', type=int, default=0, metavar='K',
                        help="animate each scenario's first K cases only (0: every case)")
    parser.add_argument('--zero-adc', action='store_true',
                        help='sfDA7 ablation: feed all-zero ADCs (the game still scores DCs)')
    parser.add_argument('--epsilon', type=float, default=0.0,
                        help='random-action probability of the network policy (default 0: greedy)')
    parser.add_argument('--loop-guard', action='store_true',
                        help='detected-loop fallback (no repeated blocked move, no step back '
                        'in a 2-cycle; core/loops.py); default: pure greedy, as the paper')
    parser.add_argument('--loop-memory', type=int, default=0, metavar='M',
                        help='with --loop-guard: also no move onto a cell of the last M '
                        'positions (default 0; -1: 8, and for a network with a seen memory '
                        'of its own only after a detected loop, as the node)')
    parser.add_argument('--dc-guard', action='store_true',
                        help='keep instructed agents in their DC: no step out of it, and from '
                        'outside only moves that bring the agent closer (core/dc_guard.py); '
                        'beyond the paper')
    parser.add_argument('--gap-guard', action='store_true',
                        help="keep uninstructed agents in the area no other agent's DC covers, "
                        'when there is one (core/dc_guard.py); beyond the paper')
    parser.add_argument('--yield-steps', type=int, default=NODE_EXECUTION.yield_steps,
                        metavar='N', help='with --dc-guard or --gap-guard: lift the area rule '
                        'for N decisions after a move another agent blocked (default '
                        f'{NODE_EXECUTION.yield_steps}, as the node; 0: never)')
    parser.add_argument('--node-defaults', action='store_true',
                        help="play the policy node's default execution (core.guards."
                        'NODE_EXECUTION: loop guard, loop memory, DC and gap guard, yield '
                        'steps as the node runs them); the guard options above are then '
                        'ignored')
    parser.add_argument('--device', default='cpu')
    parser.add_argument('--threads', type=int, default=1,
                        help='torch threads (default 1: small batches gain nothing from more, '
                        'and spinning threads crawl on a busy core; 0 = torch default)')
    args = parser.parse_args(argv)
    if args.node_defaults:
        args.loop_guard, args.loop_memory = NODE_EXECUTION.loop_guard, NODE_EXECUTION.loop_memory
        args.dc_guard, args.gap_guard = NODE_EXECUTION.dc_guard, NODE_EXECUTION.gap_guard
        args.yield_steps = NODE_EXECUTION.yield_steps
    if args.loop_memory < LOOP_MEMORY_AUTO:
        parser.error(f'--loop-memory {args.loop_memory}: expected >= {LOOP_MEMORY_AUTO}')
    if args.yield_steps < 0:
        parser.error(f'--yield-steps {args.yield_steps}: expected >= 0')
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    scenarios = args.scenario or ['paper_biased']
    try:
        if args.checkpoint:
            data = load_checkpoint(args.checkpoint, args.device)
            config = data['config_object']
            game_config = config.game
            if args.map:
                game_config = config.with_overrides([f'game.map={args.map}']).game
            net = build_net(data, args.checkpoint, args.device)
            if args.n_agents is not None:
                fit_team(net, config, args.n_agents, args.checkpoint)
                game_config = dataclasses.replace(game_config, n_agents=args.n_agents)
            world = load_world(game_config.map, game_config.cell_size)
            if not net.map_independent and tuple(world.shape) != tuple(net.grid_shape):
                raise CheckpointError(f'checkpoint {args.checkpoint!r} was trained on a '
                                      f'{tuple(net.grid_shape)} map, not {world.shape}')
            if args.zero_adc and net.kind != 'sfda7':
                raise CheckpointError(f'--zero-adc: {args.checkpoint!r} is {net.kind}, which '
                                      'reads no ADC')
            execution = Execution(loop_guard=args.loop_guard, loop_memory=args.loop_memory,
                                  dc_guard=args.dc_guard, gap_guard=args.gap_guard,
                                  yield_steps=args.yield_steps).for_network(net.has_memory)
            memory = f'{execution.loop_memory}' + (' after loops' if execution.memory_on_loops
                                                   else '')
            act_fn = network_policy(net, config, args.seed, args.device, args.epsilon,
                                    args.zero_adc, execution)
            policy = f'{net.kind}-IQN' + (f' (eps {args.epsilon:g})' if args.epsilon else '') \
                + (' (ADC zeroed)' if args.zero_adc else '') \
                + (f' (loop guard {memory})' if args.loop_guard else '') \
                + (' (DC guard)' if args.dc_guard else '') \
                + (' (gap guard)' if args.gap_guard else '')
        else:
            game_config = load_config(args.config).game if args.config else GameConfig()
            if args.map:
                game_config = dataclasses.replace(game_config, map=args.map)
            if args.n_agents is not None:
                game_config = dataclasses.replace(game_config, n_agents=args.n_agents)
            world = load_world(game_config.map, game_config.cell_size)
            act_fn = scripted_policy(args.policy, args.seed)
            policy = args.policy
        if args.gif:
            check_writable_folder(args.gif, '--gif')
        records = []
        for name in scenarios:
            recorders = {}

            def recorder_for(case_name, recorders=recorders):
                if 0 < args.gif_cases <= len(recorders):
                    return None
                recorders[case_name] = EpisodeRecorder(1)
                return recorders[case_name]
            scenario, stats, case_parts = evaluate_scenario(
                world, game_config, name, act_fn, args.episodes, args.seed, args.n_envs,
                recorder_for if args.gif else None)
            records.append(summarize(scenario.name, stats, case_parts))
            for case_name, recorder in recorders.items():
                frames = recorder.recorded[0]
                if args.gif_steps > 0:
                    frames = frames[:args.gif_steps]
                path = os.path.join(args.gif, f'{scenario.name}_{case_name}.gif')
                print(f'evaluate: {save_gif(frames, path)} ({len(frames)} frames)',
                      file=sys.stderr)
            if args.heatmaps:
                dc_names = list(case_parts[0][0].dc_names) if len(case_parts) == 1 else None
                save_heatmaps(
                    stats.heatmaps, os.path.join(args.heatmaps, f'{scenario.name}.png'),
                    f'{policy}: {scenario.name}, {len(stats.team_objects)} episodes',
                    world.walls, dc_names)
    except (CheckpointError, ConfigError, DCError, GameError, WorldError,
            FileNotFoundError, OutputError) as exc:
        print(f'evaluate: {exc}', file=sys.stderr)
        return 2
    print(markdown_table(policy, records))
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump({'policy': policy, 'checkpoint': args.checkpoint, 'seed': args.seed,
                       'results': records}, stream, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
