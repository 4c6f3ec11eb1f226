"""Lockstep throughput and decision latency of the ROS node system (real processes, loopback DDS).

Configurations (sfDA7 networks with untrained weights, `policy:=untrained_sfda7`):
  4 agents, 4 policy processes   | 4 agents, composed in one process (one batched forward pass)
  4 agents, composed + the viz node | 4 agents, composed + the sim's own markers (markers:=true)
  16 agents, composed            | 16 agents, 16 processes (--with-16-processes)
  64 agents, composed (--with-64)
Each runs sim + manager (+ policies) on its own ROS_DOMAIN_ID, one warm-up episode and then the
measured ones. The sim times every decision itself (`record_latency:=true`): decision latency =
goal k received by the sim - state k published by the sim, per agent and state; steps/s = steps
/ wall seconds of the measured episodes. This script only reads the latched /sim/episode
summaries, so it adds no process that works per step.

Then `decision_latency_p95_ms: <x>`, `decision_latency_p99_ms: <x>` and
`lockstep_steps_per_s_4agents: <x>` (all of the 4-agent, 4-process configuration, the ROS
default), and `viz_cost_steps_per_s_4agents_composed: ...` (composed: without markers, with
the viz node, with the sim's markers). `--markers-only --repeats K` runs just those three, K
times each and interleaved, so that the spread between repeats shows what is measurable.

    .venv/bin/python benchmarks/bench_ros.py [--episodes 3] [--with-16-processes]
    .venv/bin/python benchmarks/bench_ros.py --markers-only --repeats 3 --episodes 2
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

WARMUP_EPISODES = 1
"""Episodes played before the measured ones (start-up, first forward passes)."""

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)


def big_map(folder: str, n_agents: int = 16) -> str:
    """central_room with 16 (or 64) start cells (the shipped map has 8): a map YAML in
    `folder`."""
    import yaml
    from sfda_ros.core.data_files import resolve_data_path
    from sfda_ros.core.world import load_world
    with open(resolve_data_path('central_room', 'maps')) as stream:
        data = yaml.safe_load(stream)
    data['name'] = f'central_room_{n_agents}'
    if n_agents == 16:
        data['start_cells'] = [[x, y] for y in (13, 11) for x in range(21, 29)]
    else:        # every other row around the centre, free cells only
        walls = load_world('central_room').walls
        data['start_cells'] = [[x, y] for y in range(5, 20, 2) for x in range(17, 33)
                               if not walls[x, y]][:n_agents]
    path = os.path.join(folder, f'central_room_{n_agents}.yaml')
    with open(path, 'w') as stream:
        yaml.safe_dump(data, stream)
    return path


def process_figures(pid: int) -> tuple[float, float]:
    """(CPU seconds used so far, resident MiB) of a process, from /proc."""
    with open(f'/proc/{pid}/stat') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    with open(f'/proc/{pid}/status') as stream:
        rss = next(int(line.split()[1]) for line in stream if line.startswith('VmRSS:'))
    return cpu, rss / 1024


def env_for(domain: int) -> dict:
    env = dict(os.environ)
    env.setdefault('AMENT_PREFIX_PATH', os.path.dirname(os.path.dirname(sys.executable)))
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONPATH=REPO + os.pathsep + env.get('PYTHONPATH', ''), OMP_NUM_THREADS='1')
    return env


def p(**params) -> list[str]:
    out = []
    for key, value in params.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        out += ['-p', f'{key}:={value}']
    return out


def scheduling_stalls(seconds: float = 5.0, gap_s: float = 0.003) -> dict:
    """How often this machine stops a running process: a busy loop's gaps longer than gap_s.

    On a VM the host may deschedule a vCPU; no code on the guest can avoid those stalls, and
    any decision in flight when one happens takes that much longer. Run it with nothing else
    busy to read the latency tail below against it.
    """
    gaps = []
    start = last = time.perf_counter()
    while last - start < seconds:
        now = time.perf_counter()
        if now - last > gap_s:
            gaps.append(now - last)
        last = now
    gaps_ms = np.array(gaps) * 1e3
    return {'count': len(gaps), 'per_s': len(gaps) / seconds,
            'over_20ms': int((gaps_ms > 20).sum()),
            'max_ms': float(gaps_ms.max()) if len(gaps) else 0.0,
            'lost': float(gaps_ms.sum() / 1e3 / seconds)}


def decision_cost(calls: int = 500) -> dict:
    """p50 ms of one policy decision (untrained sfDA7, 1 thread): through the node's
    ConditionalCache, and through the plain forward pass it replaces."""
    import torch
    from sfda_ros.core.game import Game
    from sfda_ros.core.config import GameConfig
    from sfda_ros.core.iqn import greedy_actions
    from sfda_ros.core.world import load_world
    from sfda_ros.ros.policy_node import untrained_brain
    torch.set_num_threads(1)
    world = load_world('central_room')
    game = Game(world, GameConfig(), 1, 0)
    brain = untrained_brain('sfda7', 4, world.shape, 0, 0, 'cpu')
    walls, objects, positions = world.walls, game.objects[0], game.positions[0]
    dc, adc = game.dcs[0, 0], game.adcs[0, 0]

    def plain():
        view, position, dc_in, adc_in, _memory, _walls = brain.inputs(0, walls, objects,
                                                                      positions, dc, adc)
        with torch.inference_mode():
            quantiles = brain.net(torch.from_numpy(view), torch.from_numpy(position.copy()),
                                  torch.from_numpy(dc_in.astype(np.float32)),
                                  torch.from_numpy(adc_in.copy()), brain.taus())
        return int(greedy_actions(quantiles)[0, 0])
    out = {}
    for label, fn in (('cached', lambda: brain.act(0, walls, objects, positions, dc, adc)),
                      ('plain', plain)):
        for _ in range(20):
            fn()
        times = []
        for _ in range(calls):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        out[label] = float(np.percentile(times, 50) * 1e3)
    return out


def run_config(label, n_agents, compose, episodes, domain, map_path, log_dir, viz=''):
    """One configuration; viz: '' (no markers), 'node' (the viz node) or 'sim' (the sim's own
    markers:=true)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String
    from sfda_ros.ros import conversions as cv
    from sfda_ros.ros import qos

    env = env_for(domain)
    py = sys.executable
    scenario = 'exp2' if n_agents == 4 else 'random'
    cmds = [[py, '-m', 'sfda_ros.ros.sim_node', '--ros-args',
             *p(map=map_path, n_agents=n_agents, episodes=WARMUP_EPISODES + episodes,
                action_timeout=1.0, startup_timeout=60.0, record_latency=True,
                markers=viz == 'sim')],
            [py, '-m', 'sfda_ros.ros.manager_node', '--ros-args',
             *p(scenario=scenario, n_agents=n_agents)]]
    policy = p(policy='untrained_sfda7', n_agents=n_agents)
    if compose:
        cmds.append([py, '-m', 'sfda_ros.ros.policy_node', '--agents',
                     ','.join(map(str, range(n_agents))), '--ros-args', *policy])
    else:
        cmds += [[py, '-m', 'sfda_ros.ros.policy_node', '--ros-args', '-r',
                  f'__ns:=/agent_{i}', *policy] for i in range(n_agents)]
    if viz == 'node':    # the markers node beside the team: what RViz / Foxglove users add
        cmds.append([py, '-m', 'sfda_ros.ros.viz_node', '--ros-args', *p(n_agents=n_agents)])

    # The reader takes one latched message per episode, so it adds no load while the system
    # runs; the sim itself times each decision (state k published -> goal k received).
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('bench_reader', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    summaries = {}

    def on_episode(msg: String) -> None:
        summary = cv.msg_to_episode(msg)
        summaries[summary['episode']] = summary

    node.create_subscription(String, '/sim/episode', on_episode, qos.EPISODE)
    procs = []
    for k, cmd in enumerate(cmds):
        log = open(os.path.join(log_dir, f'{label.replace(" ", "_")}_{k}.log'), 'w')
        procs.append(subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                      start_new_session=True))
        log.close()
    started = time.monotonic()
    cpu_at_warmup = None          # CPU s of every process when the warm-up episode ended
    try:
        while len(summaries) < WARMUP_EPISODES + episodes:
            executor.spin_once(timeout_sec=0.2)
            if cpu_at_warmup is None and len(summaries) >= WARMUP_EPISODES:
                cpu_at_warmup = sum(process_figures(proc.pid)[0] for proc in procs)
            if time.monotonic() - started > 600:
                raise RuntimeError(f'{label}: only {len(summaries)} episodes in 600 s; see '
                                   f'{log_dir}')
            if any(proc.poll() is not None for proc in procs):
                raise RuntimeError(f'{label}: a node ended early; see {log_dir}')
        cpu_s = sum(process_figures(proc.pid)[0] for proc in procs) - cpu_at_warmup
    finally:
        for sig in (signal.SIGINT, signal.SIGKILL):
            for proc in procs:
                if proc.poll() is None:
                    os.killpg(proc.pid, sig)
            for proc in procs:
                try:
                    proc.wait(5)
                except subprocess.TimeoutExpired:
                    pass
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)

    measured = [summaries[e] for e in sorted(summaries)[WARMUP_EPISODES:]]
    steps = sum(s['steps'] for s in measured)
    steps_per_s = steps / sum(s['wall_s'] for s in measured)
    lat = np.array([v for s in measured for agent in s['latency_ms'] for v in agent])
    late = sum(sum(s['late']) for s in measured)
    return {'label': label, 'steps_per_s': steps_per_s, 'p50': float(np.percentile(lat, 50)),
            'p95': float(np.percentile(lat, 95)), 'p99': float(np.percentile(lat, 99)),
            'max': float(lat.max()), 'late': late, 'cpu_ms_per_step': 1e3 * cpu_s / steps,
            'states': steps, 'latency_ms': [s['latency_ms'] for s in measured]}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--episodes', type=int, default=3,
                        help='measured episodes of 200 steps (4 agents)')
    parser.add_argument('--episodes-16', type=int, default=1, help='measured episodes (16)')
    parser.add_argument('--json', default='',
                        help='write every configuration with its raw latencies to this file')
    parser.add_argument('--with-16-processes', action='store_true',
                        help='also 16 policy processes (slow to start on 2 cores)')
    parser.add_argument('--with-64', action='store_true',
                        help='also 64 agents composed in one process (1 measured episode)')
    parser.add_argument('--markers-only', action='store_true',
                        help="only the markers' cost: composed without markers, with the viz "
                             "node, with the sim's markers")
    parser.add_argument('--repeats', type=int, default=1,
                        help='with --markers-only: run the three this many times, interleaved')
    args = parser.parse_args()
    if args.markers_only:
        return markers_only(args)
    os.environ.setdefault('AMENT_PREFIX_PATH', os.path.dirname(os.path.dirname(sys.executable)))
    base = 20 + os.getpid() % 60
    results = []
    cost = decision_cost()
    print(f"one policy decision (untrained sfDA7, 1 thread): p50 {cost['cached']:.3f} ms with the "
          f"ConditionalCache, {cost['plain']:.3f} ms with the plain forward pass", flush=True)
    stalls = scheduling_stalls()
    print(f"scheduling stalls of a busy loop, 5 s before the runs: {stalls['count']} gaps > 3 ms "
          f"({stalls['over_20ms']} > 20 ms), longest {stalls['max_ms']:.1f} ms, "
          f"{100 * stalls['lost']:.1f} % of the time lost", flush=True)
    with tempfile.TemporaryDirectory() as folder:
        map16 = big_map(folder)
        configs = [('4 agents, 4 processes', 4, False, args.episodes, 'central_room', ''),
                   ('4 agents, composed', 4, True, args.episodes, 'central_room', ''),
                   ('4 agents, composed + viz', 4, True, args.episodes, 'central_room', 'node'),
                   ('4 agents, composed + sim markers', 4, True, args.episodes, 'central_room',
                    'sim'),
                   ('16 agents, composed', 16, True, args.episodes_16, map16, '')]
        if args.with_16_processes:
            configs.append(('16 agents, 16 processes', 16, False, args.episodes_16, map16, ''))
        if args.with_64:
            configs.append(('64 agents, composed', 64, True, 1, big_map(folder, 64), ''))
        for k, (label, n, compose, episodes, map_path, viz) in enumerate(configs):
            r = run_config(label, n, compose, episodes, base + k, map_path, folder, viz)
            results.append(r)
            print_result(r)
    if args.json:
        import json
        with open(args.json, 'w') as stream:
            json.dump({'decision_ms': cost, 'scheduling_stalls': stalls, 'configs': results},
                      stream)
    main4 = results[0]
    print(f"decision_latency_p95_ms: {main4['p95']:.2f}")
    print(f"decision_latency_p99_ms: {main4['p99']:.2f}")
    print(f"lockstep_steps_per_s_4agents: {main4['steps_per_s']:.1f}")
    print_markers_cost([results[1]], [results[2]], [results[3]])


def print_result(r: dict) -> None:
    print(f"{r['label']:<33} {r['steps_per_s']:7.1f} steps/s   decision latency "
          f"p50 {r['p50']:6.2f} ms  p95 {r['p95']:6.2f} ms  p99 {r['p99']:6.2f} ms  "
          f"max {r['max']:6.1f} ms  ({r['states']} states, {r['late']} late goals; "
          f"{r['cpu_ms_per_step']:.2f} CPU ms per step, all processes)", flush=True)


def print_markers_cost(plain: list, viz_node: list, sim_markers: list) -> None:
    """The summary lines: steps/s and CPU ms per step of all processes (mean and range over
    repeats; the CPU time does not depend on what else the machine runs, the rate does) and
    decision latency p95."""
    def spread(values, digits):
        extra = f' [{min(values):.{digits}f}-{max(values):.{digits}f}]' if len(values) > 1 \
            else ''
        return f'{np.mean(values):.{digits}f}{extra}'

    def figure(runs):
        return (spread([r['steps_per_s'] for r in runs], 1),
                spread([r['cpu_ms_per_step'] for r in runs], 2),
                f"{np.mean([r['p95'] for r in runs]):.2f}")
    (a, ca, pa), (b, cb, pb), (c, cc, pc) = figure(plain), figure(viz_node), figure(sim_markers)
    print(f'viz_cost_steps_per_s_4agents_composed: {a} without markers, {b} with the viz node, '
          f"{c} with the sim's markers; decision latency p95 {pa} / {pb} / {pc} ms")
    print(f'viz_cost_cpu_ms_per_step_4agents_composed: {ca} without markers, {cb} with the viz '
          f"node, {cc} with the sim's markers")


def markers_only(args) -> None:
    base = 20 + os.getpid() % 60
    runs = {'': [], 'node': [], 'sim': []}
    labels = {'': '4 agents, composed', 'node': '4 agents, composed + viz',
              'sim': '4 agents, composed + sim markers'}
    with tempfile.TemporaryDirectory() as folder:
        k = 0
        for _ in range(args.repeats):
            for viz in runs:
                r = run_config(labels[viz], 4, True, args.episodes, base + k % 60,
                               'central_room', folder, viz)
                k += 1
                runs[viz].append(r)
                print_result(r)
    print_markers_cost(runs[''], runs['node'], runs['sim'])


if __name__ == '__main__':
    main()
