"""Environment steps per second of the core game, observation building included.

One env-step = one environment advancing one step with all N agents acting. Each timed step
calls Game.step with random actions and Game.observe (local views; the DC / ADC planes are
cached per assignment), and builds the positional matrices. Prints one line per B and, last,
`env_steps_per_s_B256: <number>`.

    python benchmarks/bench_game.py [--seconds 3]
"""
import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from sfda_ros.core.config import GameConfig  # noqa: E402 - after the path set-up
from sfda_ros.core.game import Game  # noqa: E402
from sfda_ros.core.observation import positional_matrix  # noqa: E402
from sfda_ros.core.world import load_world  # noqa: E402


def measure(n_envs: int, seconds: float) -> float:
    world = load_world('central_room')
    game = Game(world, GameConfig(), n_envs=n_envs, seed=0)
    rng = np.random.default_rng(0)
    actions = rng.integers(4, size=(64, n_envs, 4))
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        if game.done:
            game.reset()
        game.step(actions[steps % 64])
        obs = game.observe()
        positional_matrix(obs.positions, world.shape)
        steps += 1
    return steps * n_envs / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=3.0, help='time per batch size')
    args = parser.parse_args()
    results = {n: measure(n, args.seconds) for n in (1, 64, 256)}
    for n, rate in results.items():
        print(f'B={n:4d} N=4: {rate:12,.0f} env-steps/s')
    print(f'env_steps_per_s_B256: {results[256]:.0f}')


if __name__ == '__main__':
    main()
