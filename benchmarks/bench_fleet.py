"""Goal latency and decisions per second of fleet_bridge with N robots (real processes).

Per configuration, on its own ROS_DOMAIN_ID: fleet_bridge on the game's central_room written as
a map_server map (0.5 m cells: 49 x 25), the manager, and the policies composed in one process
(one batched forward pass per state) with the N-independent fleet policy (`--checkpoint`;
without it, sfDA7 networks with untrained weights: the same compute, but they pick many moves
into walls, which the bridge refuses and re-asks after 0.2 s, so their tail is not the
system's). This script plays the robots in one node: it
publishes every robot's pose at 10 Hz, and `--drive` seconds after a goal arrives it publishes
the robot's pose in the goal cell (the robot got there). Goal latency = that pose published
-> the robot's next goal received (pose in -> bridge -> state -> policy -> bridge -> goal out),
per goal; decisions/s = goals received / measured seconds.

Per N it also prints the CPU seconds the policy process spent per decision, the CPU seconds of
every process (this script's robots too: on a real fleet they run elsewhere, here they share the
cores) and each process's resident memory (from /proc). It ends with
`fleet_goal_latency_p95_ms_N: <x>` and `fleet_decisions_per_s_N: <x>` for every N of `--robots`
(default 4 16), and `fleet_first_answer_latency_p95_ms_N: <x>`: the bridge's own figure (its
last /fleet/status) over the goals that no refused answer came before (a hold, blocked or wall
answer makes a robot wait 0.2 s by the game's rule), its last 2000 goals at most.

    .venv/bin/python benchmarks/bench_fleet.py [--robots 4 16 64] [--seconds 20] [--drive 0.2]
    .venv/bin/python benchmarks/bench_fleet.py --robots 64 --map procedural/aisles/100x60/3 \
        --checkpoint models/sfda7_anymap.pt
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
from bench_ros import env_for, process_figures  # noqa: E402, I100, I202 - shared with bench_ros

CELL = 0.5


def write_map(folder: str, map_name: str = 'central_room') -> str:
    """A game map (default the paper's central_room) as a map_server map (one 0.5 m pixel per
    cell) in `folder`, so a policy trained on it fits the bridge's grid (central_room: 49 x 25
    cells of 0.5 m)."""
    from PIL import Image
    import yaml
    from sfda_ros.core.world import load_world
    walls = load_world(map_name).walls                          # (X, Y), y up
    pixels = np.where(walls, 0, 254).astype(np.uint8)[:, ::-1].T  # rows top first
    Image.fromarray(pixels).save(os.path.join(folder, 'hall.pgm'))
    path = os.path.join(folder, 'hall.yaml')
    with open(path, 'w') as stream:
        yaml.safe_dump({'image': 'hall.pgm', 'resolution': CELL, 'origin': [0.0, 0.0, 0.0],
                        'negate': 0, 'occupied_thresh': 0.65, 'free_thresh': 0.25}, stream)
    return path


def write_fleet(folder: str, n: int) -> str:
    import yaml
    path = os.path.join(folder, f'fleet_{n}.yaml')
    with open(path, 'w') as stream:
        yaml.safe_dump({'robots': [{'name': f'robot_{k}'} for k in range(n)],
                        'goal_timeout': 10.0, 'pose_timeout': 5.0}, stream)
    return path


def write_scenario(folder: str, n: int) -> str:
    import yaml
    names = ['half0', 'half1', 'half2', 'half3', 'entire']
    path = os.path.join(folder, f'team_{n}.yaml')
    with open(path, 'w') as stream:
        yaml.safe_dump({'name': 'team', 'cases': [
            {'name': 'team', 'dcs': [names[k % len(names)] for k in range(n)]}]}, stream)
    return path


def start(module: str, env: dict, log, *args) -> subprocess.Popen:
    profile = os.environ.get('BENCH_FLEET_PROFILE', '')     # a folder: cProfile each process
    prefix = ['-m', 'cProfile', '-o', os.path.join(profile, f'{module}.prof')] if profile else []
    return subprocess.Popen([sys.executable, *prefix, '-m', 'sfda_ros.launcher', module, *args],
                            cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def start_cells(n: int, map_name: str = 'central_room') -> list[tuple[int, int]]:
    """n free cells of the map's largest connected free region, every other row, nearest the
    centre first (central_room, 16: the two middle rows of 8)."""
    from sfda_ros.core.maps import largest_region
    from sfda_ros.core.world import load_world
    walls = ~largest_region(load_world(map_name).walls)
    free = [(x, y) for x in range(1, walls.shape[0] - 1)
            for y in range(1, walls.shape[1] - 1, 2) if not walls[x, y]]
    centre = np.array(walls.shape) / 2
    free.sort(key=lambda c: (abs(c[1] + 0.5 - centre[1]), abs(c[0] + 0.5 - centre[0])))
    if len(free) < n:
        raise SystemExit(f'{n} robots do not fit on the map ({len(free)} start cells)')
    return free[:n]


def measure(n: int, seconds: float, drive: float, folder: str, domain: int,
            policy: list[str], map_name: str = 'central_room') -> dict:
    """Run one configuration; returns {'latency_ms': [...], 'goals': int, 'seconds': float}."""
    import rclpy
    import rclpy.executors
    from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped  # noqa: F401
    from nav_msgs.msg import Odometry
    from sfda_ros.ros import qos

    env = env_for(domain)
    log = open(os.path.join(folder, f'bench_fleet_{n}.log'), 'w')
    procs = [
        start('fleet_bridge', env, log, '--ros-args', '-p', f'fleet:={write_fleet(folder, n)}',
              '-p', f'map:={write_map(folder, map_name)}', '-p', f'cell_size:={CELL}'),
        start('manager', env, log, '--ros-args', '-p',
              f'scenario:={write_scenario(folder, n)}', '-p', f'n_agents:={n}'),
        start('policy', env, log, '--agents', ','.join(map(str, range(n))), '--ros-args',
              *policy, '-p', f'n_agents:={n}'),
    ]
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('bench_fleet_robots', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    cells = start_cells(n, map_name)
    position = [((x + 0.5) * CELL, (y + 0.5) * CELL) for x, y in cells]
    # QoS event handlers on robot 0's endpoints only, as the bridge does (qos.endpoint_events:
    # with them on all 128 endpoints this script's wait sets took half a core)
    pubs = [node.create_publisher(Odometry, f'/robot_{k}/odom', qos.STATE,
                                  event_callbacks=qos.endpoint_events('pub', k == 0))
            for k in range(n)]
    arrive_at = [None] * n          # when to publish the pose at the goal
    target = list(position)         # the goal each robot drives to
    reached_sent = [None] * n       # perf time of the pose that reached the previous goal
    latencies, goals = [], [0]
    measuring = [False]

    odometry = [Odometry() for _ in range(n)]      # one message per robot, updated in place
    for msg in odometry:
        msg.header.frame_id = 'map'
        msg.pose.pose.orientation.w = 1.0

    def publish(k):
        msg = odometry[k]
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.pose.pose.position.x, msg.pose.pose.position.y = position[k]
        pubs[k].publish(msg)

    def on_goal(k, msg):
        now = time.perf_counter()
        if measuring[0]:
            goals[0] += 1
            if reached_sent[k] is not None:
                latencies.append((now - reached_sent[k]) * 1e3)
        reached_sent[k] = None
        target[k] = (msg.pose.position.x, msg.pose.position.y)
        arrive_at[k] = now + drive

    from sfda_ros.msg import FleetStatus
    status = {}
    node.create_subscription(FleetStatus, '/fleet/status',
                             lambda msg: status.__setitem__('last', msg), qos.STATE)
    for k in range(n):
        node.create_subscription(PoseStamped, f'/robot_{k}/goal_pose',
                                 lambda msg, k=k: on_goal(k, msg), qos.STATE,
                                 event_callbacks=qos.endpoint_events('sub', k == 0))
    try:
        def spin(duration):
            end = time.perf_counter() + duration
            next_all = 0.0
            while time.perf_counter() < end:
                now = time.perf_counter()
                for k in range(n):
                    if arrive_at[k] is not None and now >= arrive_at[k]:
                        arrive_at[k] = None
                        position[k] = target[k]
                        publish(k)
                        reached_sent[k] = time.perf_counter()
                if now >= next_all:
                    for k in range(n):
                        publish(k)
                    next_all = now + 0.1
                # wait for a goal until the next arrival or pose round is due, not in fixed
                # 2 ms polls (each one a wait set of this node's 128 endpoints)
                due = min([next_all, end] + [t for t in arrive_at if t is not None])
                executor.spin_once(timeout_sec=max(0.0, due - time.perf_counter()))
        spin(20.0)                                  # start-up, discovery, first passes
        measuring[0] = True
        cpu_before = [process_figures(proc.pid)[0] for proc in procs]
        started, robots_cpu = time.perf_counter(), time.process_time()
        spin(seconds)
        elapsed = time.perf_counter() - started
        robots_cpu = time.process_time() - robots_cpu
        figures = [process_figures(proc.pid) for proc in procs]
        cpu = [after - before for (after, _rss), before in zip(figures, cpu_before)]
        rss = [mib for _cpu, mib in figures]
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for proc in procs:
            try:
                os.killpg(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        for proc in procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
        log.close()
    return {'latency_ms': latencies, 'goals': goals[0], 'seconds': elapsed,
            'status': status.get('last'), 'cpu_s': cpu, 'rss_mib': rss,
            'robots_cpu_s': robots_cpu}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='measured seconds per run')
    parser.add_argument('--drive', type=float, default=0.2,
                        help='seconds a robot takes to reach its goal cell')
    parser.add_argument('--domain', type=int, default=77, help='first ROS_DOMAIN_ID')
    parser.add_argument('--checkpoint', default=os.path.join(REPO, 'models', 'sfda7_fleet.pt'),
                        help='an N-independent checkpoint (default: the shipped fleet policy; '
                             'missing: sfDA7 with untrained weights, the same compute)')
    parser.add_argument('--robots', type=int, nargs='+', default=[4, 16],
                        help='fleet sizes to measure (default 4 16)')
    parser.add_argument('--map', default='central_room',
                        help='the facility: any game map name (e.g. procedural/aisles/100x60/3, '
                             'with --checkpoint models/sfda7_anymap.pt), written as a '
                             'map_server image of 0.5 m cells')
    args = parser.parse_args()
    if os.path.isfile(args.checkpoint):
        policy = ['-p', 'policy:=checkpoint', '-p', f'checkpoint:={args.checkpoint}']
        print(f'policy: {args.checkpoint}', flush=True)
    else:
        policy = ['-p', 'policy:=untrained_sfda7']
        print(f'policy: untrained sfDA7 ({args.checkpoint} not found)', flush=True)
    results = {}
    with tempfile.TemporaryDirectory() as folder:
        for k, n in enumerate(args.robots):
            r = measure(n, args.seconds, args.drive, folder, args.domain + k, policy, args.map)
            lat = np.asarray(r['latency_ms'])
            if lat.size == 0:
                with open(os.path.join(folder, f'bench_fleet_{n}.log')) as log:
                    print(log.read()[-3000:], file=sys.stderr)
                print(f"{n} robots: no goal measured; bridge status {r['status']}",
                      file=sys.stderr)
                return 1
            p50, p95, p99 = np.percentile(lat, [50, 95, 99])
            results[n] = (p95, r['goals'] / r['seconds'])
            print(f'{n:2d} robots: {r["goals"]} goals in {r["seconds"]:.1f} s = '
                  f'{r["goals"] / r["seconds"]:.1f} decisions/s; goal latency p50 {p50:.1f} ms, '
                  f'p95 {p95:.1f} ms, p99 {p99:.1f} ms, max {lat.max():.1f} ms '
                  f'({lat.size} samples, drive {args.drive:g} s)', flush=True)
            per_decision = 1e3 * r['cpu_s'][2] / max(1, r['goals'])
            print(f'{n:2d} robots: CPU per decision (policy process) {per_decision:.2f} ms; '
                  f'CPU s over the run: bridge {r["cpu_s"][0]:.1f}, manager {r["cpu_s"][1]:.1f}, '
                  f'policies {r["cpu_s"][2]:.1f}, robots (this script) {r["robots_cpu_s"]:.1f}; '
                  f'resident MiB: bridge {r["rss_mib"][0]:.0f}, '
                  f'manager {r["rss_mib"][1]:.0f}, policies {r["rss_mib"][2]:.0f}', flush=True)
            status = r['status']
            if status is not None:
                print(f'{n:2d} robots: first answers (the last '
                      f'{status.goal_latency_first_count} goals the bridge forwarded with no '
                      'hold, blocked or wall answer refused before) p50 '
                      f'{status.goal_latency_first_p50_ms:.1f} ms, p95 '
                      f'{status.goal_latency_first_p95_ms:.1f} ms', flush=True)
                results[n] += (status.goal_latency_first_p95_ms,)
                counters = dict(zip(status.counter_names, status.counter_values))
                print(f'{n:2d} robots: bridge counters ' + ', '.join(
                    f'{k} {v}' for k, v in sorted(counters.items())), flush=True)
    for n in args.robots:
        print(f'fleet_goal_latency_p95_ms_{n}: {results[n][0]:.1f}')
        print(f'fleet_decisions_per_s_{n}: {results[n][1]:.1f}')
        if len(results[n]) > 2:
            print(f'fleet_first_answer_latency_p95_ms_{n}: {results[n][2]:.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
