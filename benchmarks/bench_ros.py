"""Lockstep throughput and decision latency of the ROS node system (real processes, loopback DDS).

Configurations (sfDA7 networks with untrained weights, `policy:=untrained_sfda7`):
  4 agents, 4 policy processes   | 4 agents, composed in one process (one batched forward pass)
  16 agents, composed            | 16 agents, 16 processes (--with-16-processes)
Each runs sim + manager (+ policies) on its own ROS_DOMAIN_ID; this script is a probe node that
records when each state (/agents/poses) and each goal (/agent_i/goal_pose) arrives.
steps/s = distinct states per wall second after a warm-up; decision latency = goal arrival -
state arrival, per agent and state (both seen by the probe).

The last two lines are `decision_latency_p99_ms: <x>` and `lockstep_steps_per_s_4agents: <x>`
(both of the 4-agent, 4-process configuration, the ROS default).

    .venv/bin/python benchmarks/bench_ros.py [--states 600] [--with-16-processes]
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

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)


def big_map(folder: str) -> str:
    """central_room with 16 start cells (the shipped map has 8): a map YAML in `folder`."""
    import yaml
    from sfda_ros.core.config import resolve_data_path
    with open(resolve_data_path('central_room', 'maps')) as stream:
        data = yaml.safe_load(stream)
    data['name'] = 'central_room_16'
    data['start_cells'] = [[x, y] for y in (13, 11) for x in range(21, 29)]
    path = os.path.join(folder, 'central_room_16.yaml')
    with open(path, 'w') as stream:
        yaml.safe_dump(data, stream)
    return path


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


def run_config(label, n_agents, compose, states, domain, map_path, log_dir):
    import rclpy
    from geometry_msgs.msg import PoseArray, PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from sfda_ros.ros import conversions as cv
    from sfda_ros.ros import qos

    env = env_for(domain)
    py = sys.executable
    scenario = 'exp2' if n_agents == 4 else 'random'
    cmds = [[py, '-m', 'sfda_ros.ros.sim_node', '--ros-args',
             *p(map=map_path, n_agents=n_agents, episodes=0, action_timeout=1.0,
                startup_timeout=60.0)],
            [py, '-m', 'sfda_ros.ros.manager_node', '--ros-args',
             *p(scenario=scenario, n_agents=n_agents)]]
    policy = p(policy='untrained_sfda7', n_agents=n_agents)
    if compose:
        cmds.append([py, '-m', 'sfda_ros.ros.policy_node', '--agents',
                     ','.join(map(str, range(n_agents))), '--ros-args', *policy])
    else:
        cmds += [[py, '-m', 'sfda_ros.ros.policy_node', '--ros-args', '-r',
                  f'__ns:=/agent_{i}', *policy] for i in range(n_agents)]

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('bench_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    state_at = {}
    goal_at = {}

    def on_state(msg):
        state_at.setdefault(cv.stamp_to_ns(msg.header.stamp), time.perf_counter())

    def on_goal(i, msg):
        goal_at.setdefault((i, cv.stamp_to_ns(msg.header.stamp)), time.perf_counter())

    # A deeper reader history than the nodes' (qos.STATE, depth 5): the probe reads 1 + N
    # topics in Python and must not drop samples when it falls behind for a moment.
    probe_qos = QoSProfile(depth=200, reliability=qos.STATE.reliability,
                           durability=qos.STATE.durability)
    node.create_subscription(PoseArray, '/agents/poses', on_state, probe_qos)
    for i in range(n_agents):
        node.create_subscription(PoseStamped, f'/agent_{i}/goal_pose',
                                 lambda m, i=i: on_goal(i, m), probe_qos)
    procs = []
    for k, cmd in enumerate(cmds):
        log = open(os.path.join(log_dir, f'{label.replace(" ", "_")}_{k}.log'), 'w')
        procs.append(subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                      start_new_session=True))
        log.close()
    warmup = 50
    started = time.monotonic()
    try:
        while len(state_at) < warmup + states:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - started > 300:
                raise RuntimeError(f'{label}: only {len(state_at)} states in 300 s; see '
                                   f'{log_dir}')
            if any(proc.poll() is not None for proc in procs):
                raise RuntimeError(f'{label}: a node ended early; see {log_dir}')
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:       # the last goals
            executor.spin_once(timeout_sec=0.05)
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

    stamps = sorted(state_at)[warmup:warmup + states]
    span = state_at[stamps[-1]] - state_at[stamps[0]]
    steps_per_s = (len(stamps) - 1) / span
    lat = np.array([goal_at[(i, s)] - state_at[s] for s in stamps for i in range(n_agents)
                    if (i, s) in goal_at]) * 1e3
    missing = len(stamps) * n_agents - len(lat)
    return {'label': label, 'steps_per_s': steps_per_s, 'p50': float(np.percentile(lat, 50)),
            'p99': float(np.percentile(lat, 99)), 'max': float(lat.max()), 'missing': missing,
            'states': len(stamps)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--states', type=int, default=600, help='measured states (4 agents)')
    parser.add_argument('--states-16', type=int, default=200, help='measured states (16)')
    parser.add_argument('--with-16-processes', action='store_true',
                        help='also 16 policy processes (slow to start on 2 cores)')
    args = parser.parse_args()
    os.environ.setdefault('AMENT_PREFIX_PATH', os.path.dirname(os.path.dirname(sys.executable)))
    base = 20 + os.getpid() % 60
    results = []
    with tempfile.TemporaryDirectory() as folder:
        map16 = big_map(folder)
        configs = [('4 agents, 4 processes', 4, False, args.states, 'central_room'),
                   ('4 agents, composed', 4, True, args.states, 'central_room'),
                   ('16 agents, composed', 16, True, args.states_16, map16)]
        if args.with_16_processes:
            configs.append(('16 agents, 16 processes', 16, False, args.states_16, map16))
        for k, (label, n, compose, states, map_path) in enumerate(configs):
            r = run_config(label, n, compose, states, base + k, map_path, folder)
            results.append(r)
            print(f"{r['label']:<26} {r['steps_per_s']:7.1f} steps/s   decision latency "
                  f"p50 {r['p50']:6.2f} ms  p99 {r['p99']:6.2f} ms  max {r['max']:6.1f} ms  "
                  f"({r['states']} states, {r['missing']} goals missing)", flush=True)
    main4 = results[0]
    print(f"decision_latency_p99_ms: {main4['p99']:.2f}")
    print(f"lockstep_steps_per_s_4agents: {main4['steps_per_s']:.1f}")


if __name__ == '__main__':
    main()
