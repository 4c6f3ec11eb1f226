"""Train, export and evaluate in one resumable command (CPU or GPU).

    reproduce --config config/train/sfda7_iqn.yaml --run-dir runs/sfda7_s0 \\
              --export models/sfda7_s0.pt --out results/sfda7_s0 \\
              [--device cuda] [--set section.key=value ...] [--seeds 1 2 3 4] \\
              [--scenario paper_biased ...] [--episodes 10] [--loop-guard] [--dc-guard] \\
              [--gap-guard] [--no-greedy] [--jobs 2]
    reproduce --evaluate-only --export models/sfda7_iqn.pt --out results/sfda7 [...]

1. train: from scratch, or with --resume semantics when RUN_DIR/last.pt exists (so the same
   command continues an interrupted run; --set still applies, e.g. train.episodes);
2. export: RUN_DIR/last.pt -> EXPORT (weights and config only, a few MB);
3. evaluate: the exported policy on every scenario, once per evaluation seed, pure greedy and
   (with --loop-guard) with the loop guard too, (with --dc-guard) with the loop guard and the
   DC guard, (with --gap-guard) with those and the gap guard; --no-greedy skips pure greedy;
   OUT/<mode>_seed<k>.json per run and
   OUT/summary.md + summary.json: mean and standard error over the seeds; --heatmaps adds
   the per-agent heatmaps of the first seed (OUT/heatmaps_<mode>/<scenario>.png).

--evaluate-only skips steps 1 and 2 (the figures of a shipped policy).
`--device cuda` without a CUDA device stops before any work with exit 2. On a GPU the paper's
schedule is `--set train.n_envs=1 --set learner.updates_per_step=1`.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import multiprocessing
import os
import sys

import numpy as np
import torch

from sfda_ros.core.checkpoint import CheckpointError, export_policy
from sfda_ros.training import evaluate, train

DEFAULT_SCENARIOS = ('paper_biased', 'pattern1', 'pattern2', 'exp2')


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='reproduce', description=__doc__.split('\n')[0])
    parser.add_argument('--config', help='training YAML (not needed with --evaluate-only)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='SECTION.KEY=VALUE')
    parser.add_argument('--device', choices=('cpu', 'cuda'), default=None)
    parser.add_argument('--run-dir', help='run directory (not needed with --evaluate-only)')
    parser.add_argument('--evaluate-only', action='store_true',
                        help='skip training and export: evaluate the policy at --export')
    parser.add_argument('--export', required=True, help='exported policy (.pt)')
    parser.add_argument('--out', required=True, help='folder of the evaluation results')
    parser.add_argument('--scenario', action='append', default=None,
                        help=f'repeatable; default {", ".join(DEFAULT_SCENARIOS)}')
    parser.add_argument('--episodes', type=int, default=10, help='episodes per case')
    parser.add_argument('--seeds', type=int, nargs='+', default=[1, 2, 3, 4],
                        help='evaluation seeds (default 1 2 3 4; training uses train.seed)')
    parser.add_argument('--loop-guard', action='store_true',
                        help='also evaluate with the loop guard (memory 8)')
    parser.add_argument('--dc-guard', action='store_true',
                        help='also evaluate with the loop guard and the DC guard '
                        '(core/dc_guard.py; beyond the paper)')
    parser.add_argument('--gap-guard', action='store_true',
                        help='also evaluate with the loop guard, the DC guard and the gap guard '
                        '(uninstructed agents held to the area no other DC covers)')
    parser.add_argument('--jobs', type=int, default=1,
                        help='evaluations (one per mode and seed) run in this many processes')
    parser.add_argument('--no-greedy', action='store_true',
                        help='skip the pure greedy mode (evaluate only the guarded ones)')
    parser.add_argument('--heatmaps', action='store_true',
                        help='per-agent heatmaps of the first seed, OUT/heatmaps_<mode>/')
    parser.add_argument('--no-progress', action='store_true')
    args = parser.parse_args(argv)
    if not args.evaluate_only and not (args.config and args.run_dir):
        parser.error('--config and --run-dir are required unless --evaluate-only')
    if args.jobs < 1:
        parser.error('--jobs must be at least 1')
    if args.no_greedy and not (args.loop_guard or args.dc_guard or args.gap_guard):
        parser.error('--no-greedy leaves nothing to evaluate without a guard mode')
    return args


def mean_and_se(values) -> tuple[float, float]:
    """Mean and standard error of the mean (0 for a single value)."""
    values = np.asarray(values, dtype=np.float64)
    se = values.std(ddof=1) / np.sqrt(len(values)) if len(values) > 1 else 0.0
    return float(values.mean()), float(se)


def summarize_seeds(runs: dict[str, list[dict]]) -> dict:
    """{mode: [evaluate JSON per seed]} -> {mode: {scenario: figures (mean, se)}}."""
    out = {}
    for mode, per_seed in runs.items():
        table = {}
        for k, record in enumerate(per_seed[0]['results']):
            rows = [seed_run['results'][k] for seed_run in per_seed]
            shares = [r['uninstructed_outside_share'] for r in rows
                      if r['uninstructed_outside_share'] is not None]
            compliance = [r['instructed_compliance'] for r in rows
                          if r.get('instructed_compliance') is not None]
            table[record['scenario']] = {
                'objects': mean_and_se([r['objects_mean'] for r in rows]),
                'reward': mean_and_se([r['reward_mean'] for r in rows]),
                'loop_steps': mean_and_se([r['loop_steps_per_episode'] for r in rows]),
                'negative_reward_episodes': int(sum(r['negative_reward_episodes']
                                                    for r in rows)),
                'open_area_share': mean_and_se(shares) if shares else None,
                'instructed_compliance': mean_and_se(compliance) if compliance else None,
                'seeds': len(rows), 'episodes_per_seed': record['episodes']}
        out[mode] = table
    return out


def summary_markdown(summary: dict, export: str) -> str:
    lines = [f'`{export}`: mean ± standard error over evaluation seeds', '',
             '| mode | scenario | seeds × episodes | objects / episode | reward / episode | '
             'loop steps / episode | episodes with reward < 0 | instructed compliance | '
             'open-area share |',
             '|---|---|---|---|---|---|---|---|---|']
    for mode, table in summary.items():
        for scenario, f in table.items():
            share, comp = f['open_area_share'], f['instructed_compliance']
            lines.append(
                f"| {mode} | {scenario} | {f['seeds']} × {f['episodes_per_seed']} | "
                f"{f['objects'][0]:.1f} ± {f['objects'][1]:.1f} | "
                f"{f['reward'][0]:.1f} ± {f['reward'][1]:.1f} | {f['loop_steps'][0]:.1f} | "
                f"{f['negative_reward_episodes']} | "
                + ('-' if comp is None else f'{comp[0]:.3f} ± {comp[1]:.3f}') + ' | '
                + ('-' if share is None else f'{share[0]:.3f} ± {share[1]:.3f}') + ' |')
    return '\n'.join(lines) + '\n'


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.device == 'cuda' and not torch.cuda.is_available():
        print('reproduce: --device cuda but no CUDA device is available', file=sys.stderr)
        return 2
    if args.evaluate_only:
        from sfda_ros.core.checkpoint import load_checkpoint
        try:
            counters = (load_checkpoint(args.export).get('training') or {}).get('counters', {})
        except CheckpointError as exc:
            print(f'reproduce: {exc}', file=sys.stderr)
            return 2
        return evaluate_seeds(args, counters)
    last = os.path.join(args.run_dir, 'last.pt')
    train_args = (['--resume', last] if os.path.exists(last) else ['--config', args.config])
    train_args += ['--run-dir', args.run_dir] + [x for o in args.overrides for x in ('--set', o)]
    if args.device:
        train_args += ['--device', args.device]
    if args.no_progress:
        train_args.append('--no-progress')
    print(f"reproduce: train {' '.join(train_args)}", file=sys.stderr)
    code = train.main(train_args)
    if code != 0:
        return code
    try:
        counters = export_policy(last, args.export)
    except CheckpointError as exc:
        print(f'reproduce: {exc}', file=sys.stderr)
        return 2
    print(f"reproduce: exported {args.export} ({counters.get('episodes')} episodes)",
          file=sys.stderr)
    return evaluate_seeds(args, counters)


def evaluate_seeds(args, counters: dict) -> int:
    """Evaluate args.export once per seed and mode; write the per-run JSON and the summary."""
    os.makedirs(args.out, exist_ok=True)
    loop_guard = ['--loop-guard', '--loop-memory', '8']     # each guarded mode adds to it
    modes = {} if args.no_greedy else {'greedy': []}
    if args.loop_guard:
        modes['loop guard'] = loop_guard
    if args.dc_guard:
        modes['dc guard'] = loop_guard + ['--dc-guard']
    if args.gap_guard:
        modes['gap guard'] = loop_guard + ['--dc-guard', '--gap-guard']
    jobs = []                                   # (mode, evaluate arguments, JSON path)
    for mode, extra in modes.items():
        for seed in args.seeds:
            path = os.path.join(args.out, f"{mode.replace(' ', '_')}_seed{seed}.json")
            eval_args = ['--checkpoint', args.export, '--episodes', str(args.episodes),
                         '--seed', str(seed), '--json', path,
                         '--device', args.device or 'cpu'] + extra
            for scenario in args.scenario or DEFAULT_SCENARIOS:
                eval_args += ['--scenario', scenario]
            if args.heatmaps and seed == args.seeds[0]:
                eval_args += ['--heatmaps', os.path.join(
                    args.out, f"heatmaps_{mode.replace(' ', '_')}")]
            jobs.append((mode, eval_args, path))
    if args.jobs > 1:
        # separate processes (spawned: no forked torch state), one evaluation each
        context = multiprocessing.get_context('spawn')
        with concurrent.futures.ProcessPoolExecutor(args.jobs, mp_context=context) as pool:
            codes = list(pool.map(evaluate.main, [job[1] for job in jobs]))
    else:
        codes = []
        for job in jobs:
            codes.append(evaluate.main(job[1]))
            if codes[-1] != 0:
                break
    failed = [code for code in codes if code != 0]
    if failed:
        return failed[0]
    runs = {mode: [] for mode in modes}
    for mode, _, path in jobs:
        with open(path, encoding='utf-8') as stream:
            runs[mode].append(json.load(stream))
    summary = summarize_seeds(runs)
    with open(os.path.join(args.out, 'summary.json'), 'w', encoding='utf-8') as stream:
        json.dump({'export': args.export, 'episodes': counters.get('episodes'),
                   'summary': summary}, stream, indent=2)
    text = summary_markdown(summary, args.export)
    with open(os.path.join(args.out, 'summary.md'), 'w', encoding='utf-8') as stream:
        stream.write(text)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
