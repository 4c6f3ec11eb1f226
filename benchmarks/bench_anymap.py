"""Decision cost of a map-independent policy on a large map, against the alternative design.

    python benchmarks/bench_anymap.py [--checkpoint models/sfda7_anymap.pt] [--map MAP]
                                      [--agents 64] [--repeat 20] [--threads 1]

The policy process's path (core.model.ConditionalCache, as TeamBatch.decide_shared runs it):
every agent of a team of --agents decides in one batch on a --map (default a 100 x 60
procedural facility), with its own seen memory, DC and ADC. Two networks of the same widths:
- `working grid`: the checkpoint (its conditional planes resampled to model.working_grid);
- `native grid`: the same model built for the map's own grid (what "a positional table per
  patch of the map" costs: the token count grows with the map's area), random weights.
Prints, per design, the CPU ms per batched decision step and per agent, and the start-up cost
(the position table of every cell); the last lines are
`anymap_ms_per_agent_<agents>: <x>` and `native_ms_per_agent_<agents>: <x>`.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from sfda_ros.core.checkpoint import build_net, load_checkpoint  # noqa: E402
from sfda_ros.core.dc import aggregate_adc, named_dc  # noqa: E402
from sfda_ros.core.model import ConditionalCache, SfdaNet  # noqa: E402
from sfda_ros.core.observation import local_views, make_memory  # noqa: E402
from sfda_ros.core.world import load_world  # noqa: E402


def step_inputs(world, n: int, seed: int = 0, memory: str = 'seen'):
    """One state of n agents spread over the map's free cells: (view, position, dc, adc,
    memory, walls), each (1, n, ...) as the cache takes them; `memory` the model.memory kind
    whose planes it builds."""
    rng = np.random.default_rng(seed)
    free = np.argwhere(world.object_area)
    positions = free[rng.choice(len(free), n, replace=False)]
    objects = np.zeros(world.shape, bool)
    objects.flat[rng.choice(objects.size, 300, replace=False)] = True
    objects &= world.object_area
    names = ['half0', 'half1', 'quad0', 'quad3', 'entire']
    dcs = np.stack([named_dc(names[k % len(names)], world.shape) for k in range(n)])
    adcs = aggregate_adc(dcs) / max(1, n - 1) * 3.0
    view = local_views(world.walls, objects[None], positions[None], 7, 'self_others')
    seen = make_memory(memory or 'seen', 1, n, world.shape, 7)
    for _ in range(30):                           # some history, as after a few steps
        moved = np.clip(positions + rng.integers(-3, 4, positions.shape), 0,
                        np.array(world.shape) - 1)[None]
        seen.update(moved, moved, adcs[None])
    walls = np.broadcast_to(world.walls.astype(np.float32), (1, n) + world.shape)
    return (view.astype(np.float32), positions[None], dcs[None].astype(np.float32),
            adcs[None].astype(np.float32), seen.planes(0.98), walls)


def measure(net, inputs, repeat: int) -> dict:
    start = time.process_time()
    cache = ConditionalCache(net.eval())
    setup = time.process_time() - start
    n = inputs[0].shape[1]
    taus = torch.rand(1, n, 4)
    cache(*inputs[:4], taus, inputs[4], inputs[5])            # encodes the DC / ADC / map
    start = time.process_time()
    for _ in range(repeat):
        cache(*inputs[:4], taus, inputs[4], inputs[5])
    per_step = (time.process_time() - start) / repeat
    return {'setup_s': setup, 'step_ms': per_step * 1e3, 'agent_ms': per_step * 1e3 / n}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--checkpoint', default=os.path.join(ROOT, 'models', 'sfda7_anymap.pt'))
    parser.add_argument('--map', default='procedural/aisles/100x60/1005')
    parser.add_argument('--agents', type=int, default=64)
    parser.add_argument('--repeat', type=int, default=20)
    parser.add_argument('--threads', type=int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    data = load_checkpoint(args.checkpoint)
    net = build_net(data, args.checkpoint)
    world = load_world(args.map)
    inputs = step_inputs(world, args.agents, memory=net.config.memory)
    print(f'{args.agents} agents batched on {args.map} ({world.shape[0]} x {world.shape[1]}), '
          f'{args.threads} torch thread(s), CPU time')
    torch.manual_seed(0)
    native_config = dataclasses.replace(net.config, working_grid=())
    native = SfdaNet(native_config, net.n_local_channels, net.view_size, world.shape, 1,
                     net.adc_scale)
    figures = {}
    for label, model in (('working grid', net), ('native grid', native)):
        tokens = model.streams['dc'].patches_x * model.streams['dc'].patches_y
        result = measure(model, inputs, args.repeat)
        figures[label] = result
        print(f'{label:>12}: {tokens} patches per stream; start-up {result["setup_s"]:.2f} s; '
              f'{result["step_ms"]:.1f} ms per step = {result["agent_ms"]:.2f} ms per agent')
    print(f"anymap_ms_per_agent_{args.agents}: {figures['working grid']['agent_ms']:.2f}")
    print(f"native_ms_per_agent_{args.agents}: {figures['native grid']['agent_ms']:.2f}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
