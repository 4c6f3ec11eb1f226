"""`bringup`: start sim + manager + N policy nodes, play episodes, report, shut down cleanly.

The Python equivalent of launch/sfda.launch.py for installs without `launch` (the PyPI wheels):
the same executables (`python -m sfda_ros.ros.<node>`), namespaces and parameters.

    bringup --scenario pattern1 --episodes 3            # what `make demo` runs
    bringup --policy greedy --compose --out runs/demo   # scripted, policies in one process

It prints objects per episode (from /sim/episode), writes episodes.json and per-agent collection
heatmaps (PNG) into --out, then stops every child (SIGINT, then SIGTERM, then SIGKILL; children
also die with this process) and exits 0 when every episode arrived and every child ended.
Every node is required (nav2's behaviour): one that exits with an error (a policy whose
checkpoint cannot drive the team: 3; a bad parameter: 2) stops the team, and bringup prints
that node's last line and exits with its status.
"""

from __future__ import annotations

import argparse
import ctypes
import functools
import json
import os
import signal
import subprocess
import sys
import time

from sfda_ros.core.dc import reassigns_during_play
from sfda_ros.core.protocol import agent_ns
from sfda_ros.core.team import TEAM
from sfda_ros.launcher import DUMP_STACKS, exit_if_stuck


def default_checkpoint() -> str:
    """The shipped policy (core.checkpoint.SHIPPED_POLICIES: the users' sfDA7, then the
    faithful one) in models/ (share/sfda_ros/models when installed), or ''."""
    from sfda_ros.core.checkpoint import shipped_policy
    return shipped_policy()


def parse_args(argv):
    parser = argparse.ArgumentParser(prog='bringup', description=__doc__.split('\n')[0])
    parser.add_argument('--params-file', default='',
                        help='ROS parameter file for every node (e.g. config/ros/sfda.yaml); '
                             'the options below override it')
    parser.add_argument('--scenario', default=TEAM.scenario, help='config/scenarios/<name> '
                        f'(default {TEAM.scenario})')
    parser.add_argument('--case', default=TEAM.case, help='case index or name of the scenario')
    parser.add_argument('--episodes', type=int, default=3)
    parser.add_argument('--episode-steps', type=int, default=None, help='H (paper: 200)')
    parser.add_argument('--n-agents', type=int, default=TEAM.n_agents)
    parser.add_argument('--map', default=TEAM.map)
    parser.add_argument('--seed', type=int, default=TEAM.seed)
    parser.add_argument('--policy', default='auto',
                        help='auto (shipped checkpoint, else greedy), checkpoint, greedy, '
                             'adc_greedy, local_greedy, local_adc_greedy, local_scout, '
                             'local_adc_scout, random, untrained_sfda7, untrained_sfda6')
    parser.add_argument('--checkpoint', default='', help='checkpoint for --policy checkpoint')
    parser.add_argument('--dc-guard', action=argparse.BooleanOptionalAction, default=None,
                        help="model policies keep instructed agents in their DC (the node's "
                             'default: on)')
    parser.add_argument('--gap-guard', action=argparse.BooleanOptionalAction, default=None,
                        help='model policies hold an uninstructed agent to the area no other '
                             "DC covers (the node's default: on)")
    parser.add_argument('--compose', action='store_true',
                        help='run the N policy nodes in one process (one executor)')
    parser.add_argument('--mode', default=None, choices=('lockstep', 'realtime'))
    parser.add_argument('--action-timeout', type=float, default=None)
    parser.add_argument('--out', default='runs/demo', help='folder for logs, JSON and PNGs')
    parser.add_argument('--record', default='',
                        help='record the run into this MCAP file (the record node; ros2 bag '
                             'and Foxglove open it); state 0 waits for the recorder')
    parser.add_argument('--gif', default='',
                        help='folder for one animation per episode (replayed from the '
                             'recording; --record defaults to <out>/run.mcap then)')
    parser.add_argument('--timeout', type=float, default=120.0,
                        help='seconds allowed per episode before giving up')
    args = parser.parse_args(argv)
    if args.gif and not args.record:
        args.record = os.path.join(args.out, 'run.mcap')
    # auto without --checkpoint: the nodes' own default (on another map than the shipped
    # policy's they take the map-independent one), reported as the shipped policy
    args.shipped_default = args.policy == 'auto' and not args.checkpoint
    if args.policy == 'auto':
        args.checkpoint = args.checkpoint or default_checkpoint()
        args.policy = 'checkpoint' if args.checkpoint else 'greedy'
    return args


def ros_params(params: dict) -> list[str]:
    """-p arguments of the values that are set (None: the parameter file / node default)."""
    out = []
    for key, value in params.items():
        if value is None:
            continue
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        elif isinstance(value, str):
            value = f"'{value}'" if not value or value[0].isdigit() else value
        out += ['-p', f'{key}:={value}']
    return out


def node_commands(args) -> list[tuple[str, list[str]]]:
    """(label, argv) of every process, as the launch file describes them."""
    py = sys.executable
    head = ['--ros-args'] + (['--params-file', args.params_file] if args.params_file else [])
    sim = {'map': args.map, 'n_agents': args.n_agents, 'seed': args.seed,
           'episodes': args.episodes, 'episode_steps': args.episode_steps, 'mode': args.mode,
           'action_timeout': args.action_timeout,
           # a manager re-assigning DCs by itself: state 0 waits for each episode's DCs
           'episode_dcs': True if reassigns_during_play(args.scenario) else None,
           'wait_for_recorder': True if args.record else None}
    manager = {'scenario': args.scenario,
               'case': str(args.case),
               'n_agents': args.n_agents}
    policy = {'policy': args.policy,
              'checkpoint': None if args.shipped_default else args.checkpoint or None,
              'seed': args.seed,
              'n_agents': args.n_agents, 'dc_guard': args.dc_guard, 'gap_guard': args.gap_guard}
    cmds = [('record', [py, '-m', 'sfda_ros.launcher', 'record', args.record, '--n-agents',
                        str(args.n_agents)])] if args.record else []
    cmds += [('sim', [py, '-m', 'sfda_ros.launcher', 'sim', *head, *ros_params(sim)]),
             ('manager', [py, '-m', 'sfda_ros.launcher', 'manager', *head,
                          *ros_params(manager)])]
    if args.compose:
        agents = ','.join(str(i) for i in range(args.n_agents))
        cmds.append(('policies', [py, '-m', 'sfda_ros.launcher', 'policy', '--agents', agents,
                                  *head, *ros_params(policy)]))
    else:
        for i in range(args.n_agents):
            cmds.append((agent_ns(i), [py, '-m', 'sfda_ros.launcher', 'policy', *head,
                                       '-r', f'__ns:=/{agent_ns(i)}', *ros_params(policy)]))
    return cmds


def _die_with_parent():
    """preexec_fn: the child gets SIGTERM if bringup dies (Linux), so nothing is orphaned."""
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass
    os.setpgid(0, 0)


SIGINT_WAIT = 5.0
"""Seconds a child has to end after SIGINT before it is asked for its stacks and escalated."""
STOP_GAP = 0.2
"""Seconds between one child's end and the next one's SIGINT (see Children.stop)."""


class Children:
    """The node processes; stop() ends them all, gently first."""

    def __init__(self, log_dir: str):
        self.log_dir = log_dir
        self.procs = []

    def start(self, label: str, argv: list[str]) -> None:
        log = open(os.path.join(self.log_dir, f'{label}.log'), 'w')
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                preexec_fn=_die_with_parent)
        log.close()
        self.procs.append((label, proc))

    def dead(self) -> list[tuple[str, int]]:
        return [(label, p.returncode) for label, p in self.procs if p.poll() is not None]

    def last_line(self, label: str) -> str:
        """The last non-empty line of a child's log (a node's one-line reason for its exit)."""
        try:
            with open(os.path.join(self.log_dir, f'{label}.log'), errors='replace') as log:
                lines = [line.strip() for line in log if line.strip()]
        except OSError:
            return ''
        return lines[-1] if lines else ''

    def stop(self) -> bool:
        """SIGINT to one child after the other, the last started first (policies, manager,
        sim), each given SIGINT_WAIT s; then SIGTERM, then SIGKILL to what is left, whose
        Python stacks are first written into their logs. True when every child ended by itself.

        One at a time, STOP_GAP apart: with every child stopped at once, the manager or the
        sim deadlocked in destroy_node in about 1 of 150-250 bring-ups here, its participant's
        destruction waiting on a discovery callback for a peer that was leaving at the same time
        (launcher.exit_if_stuck has the native stack).
        """
        for k, (_label, p) in enumerate(reversed(self.procs)):
            if p.poll() is None:
                if k:
                    time.sleep(STOP_GAP)      # the last one's leaving handled by the others
                self._signal(p, signal.SIGINT)
                self._wait([p], SIGINT_WAIT)
        alive = [(label, p) for label, p in self.procs if p.poll() is None]
        if not alive:
            return True
        self.dump_stacks(alive)
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for _label, p in alive:
                self._signal(p, sig)
            self._wait([p for _label, p in alive], 3.0)
            alive = [(label, p) for label, p in alive if p.poll() is None]
        return False

    @staticmethod
    def _signal(p: subprocess.Popen, sig: int) -> None:
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            pass

    @staticmethod
    def _wait(procs: list, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        for p in procs:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass

    def dump_stacks(self, alive: list) -> None:
        """Have the children that ignored SIGINT write their Python stacks into their logs."""
        for label, p in alive:
            try:
                os.kill(p.pid, DUMP_STACKS)
            except ProcessLookupError:
                continue
            log = os.path.join(self.log_dir, f'{label}.log')
            print(f'bringup: {label} did not end within {SIGINT_WAIT:g} s of SIGINT; its thread '
                  f'stacks: {log}', file=sys.stderr)
        time.sleep(0.5)


def write_heatmaps(episodes: list[dict], out: str, map_name: str, n_agents: int) -> list[str]:
    """Per-agent collection heatmaps over all episodes: heatmaps.png + heatmap_agent_<i>.png."""
    from sfda_ros.core.plots import heatmaps_from_collections, save_heatmaps
    from sfda_ros.core.world import load_world
    world = load_world(map_name)
    counts = heatmaps_from_collections(
        [row for summary in episodes for row in summary.get('collections', [])], n_agents,
        world.shape)
    return save_heatmaps(counts, os.path.join(out, 'heatmaps.png'),
                         f'where each agent collected ({len(episodes)} episodes)', world.walls,
                         agent_paths=[os.path.join(out, f'heatmap_{agent_ns(i)}.png')
                                      for i in range(n_agents)])


def collect_episodes(args, children: Children, episodes: list, closers: list) -> tuple | None:
    """Listen on /sim/episode, appending each summary to `episodes`, until --episodes arrived
    (or a timeout / a dead sim). Every node is required, as nav2's are: the first that ends
    with a non-zero status ends the run, and its (label, status) is returned. The listener's
    teardown goes into `closers`: the caller runs it once the children are stopped and the
    results written, so a hang in it loses nothing."""
    import rclpy
    from std_msgs.msg import String
    from sfda_ros.ros import conversions as cv
    from sfda_ros.ros import qos
    from sfda_ros.ros.process import make_executor

    def on_episode(msg):
        try:
            summary = cv.msg_to_episode(msg)
        except cv.ConversionError as exc:
            print(f'bringup: ignored a /sim/episode message: {exc}', file=sys.stderr)
            return
        episodes.append(summary)
        print(f"episode {summary['episode']}: objects {summary.get('objects_total')} "
              f"per agent {summary['objects']}, reward {summary.get('reward_total', 0):.0f}"
              f", late {sum(summary.get('late', []))}", flush=True)

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=rclpy.SignalHandlerOptions.NO)
    closers.append(functools.partial(rclpy.try_shutdown, context=context))
    node = rclpy.create_node('bringup', context=context)
    executor = make_executor(context)
    executor.add_node(node)
    closers[:0] = [executor.shutdown, node.destroy_node]
    node.create_subscription(String, '/sim/episode', on_episode, qos.EPISODE)
    deadline = time.monotonic() + args.timeout * (args.episodes + 1)
    while len(episodes) < args.episodes and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
        dead = children.dead()
        failed = [(label, code) for label, code in dead if code != 0]
        if failed:
            return failed[0]
        if any(label in ('sim', 'manager') for label, _ in dead) or \
                len(dead) == len(children.procs):
            print(f'bringup: node(s) ended early: {dead}; see {children.log_dir}',
                  file=sys.stderr)
            break
    return None


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    from sfda_ros.core.animation import check_writable_folder, OutputError
    try:                          # every output path is checked before a node starts
        check_writable_folder(args.out, 'output folder')
        if args.record:
            check_writable_folder(os.path.dirname(os.path.abspath(args.record)),
                                  'recording folder')
        if args.gif:
            check_writable_folder(args.gif, 'GIF folder')
    except OutputError as exc:
        print(f'bringup: {exc}', file=sys.stderr)
        sys.exit(2)
    log_dir = os.path.join(args.out, 'logs')
    os.makedirs(log_dir, exist_ok=True)
    default_note = ' (the shipped default; on another map the policies take the ' \
        'map-independent one)' if args.shipped_default else ''
    print(f'bringup: {args.n_agents} agents, scenario {args.scenario} case '
          f'{args.case or 0}, policy {args.policy}'
          f'{" " + args.checkpoint if args.checkpoint else ""}{default_note}'
          f', {args.episodes} episodes; '
          f'logs in {log_dir}', flush=True)
    children = Children(log_dir)
    interrupted = False
    episodes, closers = [], []   # closers: this process's own ROS teardown, run last
    stopping = False
    required = None              # (label, status) of a node that ended the run by failing

    def on_signal(signum, _frame):
        nonlocal interrupted
        first, interrupted = not interrupted, True
        if first and not stopping:    # once, and never into the stop: it escalates by itself
            raise KeyboardInterrupt

    # Both installed explicitly, as `ros2 launch` does: a SIGINT ignored at start-up (what a
    # non-interactive shell's `bringup &` inherits) must still stop the team.
    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        for label, cmd in node_commands(args):
            children.start(label, cmd)
        required = collect_episodes(args, children, episodes, closers)
        if required is not None:
            label, status = required
            print(f'bringup: {label} exited with status {status}, stopping the team: '
                  f'{children.last_line(label)}', file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        interrupted = True
        print('bringup: interrupted, shutting down', file=sys.stderr)
    finally:
        stopping = True
        clean = children.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    failed = [(label, p.returncode) for label, p in children.procs if p.returncode not in (
        0, -signal.SIGINT)]
    if episodes:
        with open(os.path.join(args.out, 'episodes.json'), 'w') as stream:
            json.dump(episodes, stream)
        paths = write_heatmaps(episodes, args.out, args.map, args.n_agents)
        total = [e.get('objects_total', sum(e['objects'])) for e in episodes]
        print(f'objects per episode: {total} (mean {sum(total) / len(total):.1f}); '
              f'heatmaps: {", ".join(paths)}', flush=True)
    if args.record and os.path.exists(args.record):
        print(f'recording: {args.record} (`replay {args.record}` for its figures)', flush=True)
        if args.gif:
            from sfda_ros.ros.replay import main as replay
            replay([args.record, '--gif', args.gif])
    if not clean or failed:
        print(f'bringup: not every node ended cleanly: {failed}; see {log_dir}',
              file=sys.stderr)
    if len(episodes) < args.episodes and not interrupted and required is None:
        print(f'bringup: only {len(episodes)} of {args.episodes} episodes arrived; see '
              f'{log_dir}', file=sys.stderr)
    ok = len(episodes) >= args.episodes and clean and not failed
    code = 130 if interrupted else 0 if ok else 1
    if required is not None and not interrupted:
        code = required[1] if required[1] > 0 else 1
    with exit_if_stuck():
        for close in closers:
            close()
    sys.exit(code)


if __name__ == '__main__':
    main()
