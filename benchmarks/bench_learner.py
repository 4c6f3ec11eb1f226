"""Throughput of the sfDA7-IQN learner on this machine (1 torch thread unless --threads).

    python benchmarks/bench_learner.py [--config config/train/sfda7_iqn.yaml] [--threads 1]
                                       [--steps 100] [--set section.key=value ...]

Prints agent decisions/s of batched greedy inference (B * N = 4 and 256), gradient updates/s
at batch 32 and at the config's batch, and env-steps/s of the config's whole training loop
(acting, game, replay and updates after warm-up). The last line is
`train_env_steps_per_s: <number>`.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from sfda_ros.core.agent import act, Learner  # noqa: E402
from sfda_ros.core.config import load_config  # noqa: E402
from sfda_ros.core.model import Planes  # noqa: E402
from sfda_ros.core.replay import ReplayBuffer  # noqa: E402
from sfda_ros.core.world import load_world  # noqa: E402
from sfda_ros.training.train import Trainer  # noqa: E402


def timed(fn, repeat: int) -> tuple[float, float]:
    """(wall, CPU) seconds per call. With one thread the CPU time is what an idle core would
    take; the wall time also counts waiting for a core shared with other processes."""
    fn()
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat, (time.process_time() - cpu) / repeat


def fake_inputs(rng, b, n, c, r, shape, n_dc=5, n_adc=35):
    view = (rng.random((b, n, c, r, r)) < 0.2).astype(np.uint8)
    positions = np.stack([rng.integers(1, shape[0] - 1, (b, n)),
                          rng.integers(1, shape[1] - 1, (b, n))], -1)
    dc_table = (torch.rand(n_dc, *shape) < 0.5).float()
    adc_table = torch.randint(0, 4, (n_adc, *shape)).float()
    dc = Planes(dc_table, torch.as_tensor(rng.integers(0, n_dc, (b, n))))
    adc = Planes(adc_table, torch.as_tensor(rng.integers(0, n_adc, (b, n))))
    return view, positions, dc, adc


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--config', default=os.path.join(ROOT, 'config', 'train',
                                                         'sfda7_iqn.yaml'))
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--steps', type=int, default=100,
                        help='vector steps timed in the training loop (after warm-up)')
    parser.add_argument('--set', dest='overrides', action='append', default=[])
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    config = load_config(args.config, args.overrides)
    g, lc = config.game, config.learner
    world = load_world(g.map)
    from sfda_ros.core.observation import n_local_channels
    c = n_local_channels(g.n_agents, g.agent_channels)
    rng = np.random.default_rng(0)
    learner = Learner(config, world.shape, c)
    print(f'config {args.config} {args.overrides}: {config.model.kind}, '
          f'{learner.n_members} network(s), {torch.get_num_threads()} thread(s), '
          f'matmul {config.train.matmul_precision}')
    for b in (1, 64):
        view, positions, dc, adc = fake_inputs(rng, b, g.n_agents, c, g.view_size, world.shape)
        seconds, cpu = timed(lambda: act(learner.online, view, positions, dc, adc, 0.0,
                                         lc.n_action_quantiles, rng, learner.generator), 20)
        print(f'inference B*N = {b * g.n_agents:4d}: {b * g.n_agents / seconds:9.0f} '
              f'agent decisions/s wall, {b * g.n_agents / cpu:9.0f} per CPU-s '
              f'({seconds * 1e3:.1f} ms per call)')
    replay = ReplayBuffer(2048, g.n_agents, c, g.view_size)
    for _ in range(32):
        view, positions, dc, adc = fake_inputs(rng, 64, g.n_agents, c, g.view_size,
                                               world.shape)
        replay.add(view, positions, dc.index.numpy(), adc.index.numpy(),
                   rng.integers(0, 4, (64, g.n_agents)),
                   rng.random((64, g.n_agents)).astype(np.float32), view, positions)
    for batch_size in sorted({32, lc.batch_size, 128}):
        def update():
            batch = replay.sample(batch_size, learner.n_members, rng)
            learner.update(batch, dc.table, adc.table)
        seconds, cpu = timed(update, 10)
        samples = batch_size * learner.n_members
        tag = ' (config default)' if batch_size == lc.batch_size else ''
        print(f'update batch {batch_size:4d} per network{tag}: {1 / seconds:7.2f} updates/s wall '
              f'({1 / cpu:.2f} per CPU-s), {samples / cpu:7.0f} samples per CPU-s '
              f'({seconds * 1e3:.0f} ms wall per update)')
    # The whole loop: episodes shortened to --steps vector steps (the per-step cost does not
    # depend on H); the first round fills the warm-up and is not timed.
    b = config.train.n_envs
    horizon = max(args.steps, int(np.ceil(lc.warmup_steps / b)) + 1)
    loop_config = config.with_overrides([f'game.episode_steps={horizon}'])
    with tempfile.TemporaryDirectory() as run_dir:
        trainer = Trainer(loop_config, run_dir, progress=False)
        trainer._round()
        steps0, updates0 = trainer.state.env_steps, trainer.learner.updates
        start, cpu = time.perf_counter(), time.process_time()
        trainer._round()
        seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    env_steps = trainer.state.env_steps - steps0
    updates = trainer.learner.updates - updates0
    print(f'training loop: {env_steps} env steps, {updates} updates in {seconds:.1f} s '
          f'(B = {b}, H shortened to {horizon}, batch {lc.batch_size}, '
          f'{lc.updates_per_step} updates per vector step)')
    rate, cpu_rate = env_steps / seconds, env_steps / cpu
    print(f'training loop: {rate:.1f} env-steps/s wall, {cpu_rate:.1f} per CPU-s (the CPU '
          f'figure is what an unshared core gives; the wall figure counts waiting for a core)')
    for name, value in (('wall', rate), ('CPU', cpu_rate)):
        hours = 20_000 * g.episode_steps / value / 3600
        print(f'paper-scale run (20,000 episodes x {g.episode_steps} steps) at the {name} '
              f'rate: {hours:.1f} h')
    print(f'train_env_steps_per_s: {rate:.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
