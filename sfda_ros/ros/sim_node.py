"""`sim`: the object collection game (core Game, B = 1) as a ROS 2 node.

Publishes /clock, latched /map, /objects, /agents/poses, /agent_i/odom, /sim/episode (JSON) and
/sim/summary (sfda_ros/EpisodeSummary, the same episode as fields);
consumes /agent_i/goal_pose and /agent_i/dc (the DC decides the reward). All game rules live in
sfda_ros.core.game; this node only moves messages in and out.

Lockstep (default, reproducible): state k (stamped k * step_period, k counted over episodes) is
published (and re-published every `resend_period` while unanswered); the node steps as soon as
every agent's goal stamped k has arrived, or after `action_timeout` seconds, when every agent
without a goal holds still (core HOLD; counted, logged). After a DC change the next state waits
(at most `adc_settle`) for the manager's matching ADCs. Realtime: the node steps at `rate_hz`
with the latest goal of each agent. With `episode_dcs` (a manager that draws new DCs per
episode), state 0 of each episode also waits (at most `episode_dc_timeout`) until every agent's
DC has arrived again, so no step is scored with the previous episode's DCs; `dc_changes` in
/sim/episode counts the DC changes that took effect during an episode's steps.

A goal must be a point in a cell adjacent to the agent's cell: that is the move. A goal on the
agent's own cell is an explicit hold (the paper has no "stay" action; policies never send one, a
robot navigator may). Anything else - not adjacent, outside the map, another frame, a stamp from
the past or the future - is rejected with a log line and a counter, and the agent holds still.
A repeated goal for a state already answered (the answer to a re-published state) is dropped.
"""

from __future__ import annotations

import collections
import time

from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry
import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from sfda_ros.core import game as core_game
from sfda_ros.core.config import GameConfig
from sfda_ros.core.dc import aggregate_adc
from sfda_ros.core.world import load_world, WorldError
from sfda_ros.msg import EpisodeSummary
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos
from sfda_ros.ros.params import accept_dc, agent_ns, check, declare, ParameterError
from sfda_ros.ros.params import log_limited, report_unknown_agents
from sfda_ros.ros.params import spin_single_node

_DEFAULT_GAME = GameConfig()

PARAMETERS = {
    'map': (_DEFAULT_GAME.map, 'map name in config/maps/, an ASCII map YAML path or a nav2 '
                               'map_server YAML (PGM / PNG image)'),
    'cell_size': (0.0, 'map_server maps: metres per game cell (0: one cell per image pixel)'),
    'n_agents': (_DEFAULT_GAME.n_agents, 'N, number of agents (namespaces agent_0..agent_{N-1})'),
    'n_objects': (_DEFAULT_GAME.n_objects, 'objects kept in the world'),
    'episode_steps': (_DEFAULT_GAME.episode_steps, 'H, steps per episode'),
    'seed': (0, 'game seed (objects, contests); the same seed and policy replay exactly'),
    'episodes': (0, 'episodes to play, then stop stepping (0: forever)'),
    'step_period': (0.1, 'sim seconds per step (/clock advances by this each step)'),
    'action_timeout': (0.5, 'lockstep: wall seconds to wait for goals before late agents hold'),
    'resend_period': (0.1, 'lockstep: re-publish an unanswered state every this many seconds'),
    'adc_settle': (1.0, 'lockstep: after a DC change, hold the next state up to this many '
                        "seconds until the manager's ADCs match"),
    'episode_dcs': (False, 'lockstep: DCs are re-assigned after every episode (manager scenario '
                           'random, or cycle_cases): state 0 of each episode waits for every '
                           "agent's new DC and the matching ADCs"),
    'episode_dc_timeout': (1.0, 'lockstep: at most this many wall seconds for episode_dcs'),
    'startup_timeout': (10.0, 'wall seconds to wait for every policy and DC before state 0'),
    'mode': ('lockstep', "'lockstep' (reproducible) or 'realtime' (steps at rate_hz)"),
    'rate_hz': (10.0, 'realtime: steps per wall second'),
    'max_rate_hz': (0.0, 'lockstep: at most this many steps per wall second (0: no limit)'),
    'resolution': (0.0, 'ASCII maps: metres per cell of /map (0: 1.0); map_server maps: the '
                        'cell size'),
    'origin_x': (0.0, 'ASCII maps: map frame x of the corner of cell (0, 0); map_server maps: '
                      "the map's origin"),
    'origin_y': (0.0, 'ASCII maps: map frame y of the corner of cell (0, 0)'),
    'frame_id': (cv.MAP_FRAME, 'frame of every grid and pose'),
    'publish_odom': (True, 'publish /agent_i/odom every step'),
    'record_trajectory': (False, "add every step's positions and actions to /sim/episode"),
    'record_latency': (False, 'lockstep: add every decision latency (ms) to /sim/episode'),
    'exit_when_done': (False, 'with episodes > 0: end the process (exit 0) 1 s after the last '
                              'episode (the launch file then ends the launch)'),
}


FIRST_STATE_TIMEOUT = 6.0
"""Wall seconds the very first state waits for goals (at least action_timeout)."""


def latency_summary(samples_ms) -> dict:
    """{'count', 'p50', 'p99', 'max'} (ms, 3 decimals) of decision latencies; zeros if none."""
    values = np.asarray(samples_ms, dtype=np.float64)
    if values.size == 0:
        return {'count': 0, 'p50': 0.0, 'p99': 0.0, 'max': 0.0}
    p50, p99 = np.percentile(values, [50, 99])
    return {'count': int(values.size), 'p50': round(float(p50), 3),
            'p99': round(float(p99), 3), 'max': round(float(values.max()), 3)}


class SimNode(Node):
    """The game as a node; see the module docstring for the protocol."""

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        p = declare(self, PARAMETERS)
        check(p['n_agents'] >= 1, 'n_agents', p['n_agents'], '>= 1')
        check(p['n_objects'] >= 0, 'n_objects', p['n_objects'], '>= 0')
        check(p['seed'] >= 0, 'seed', p['seed'], '>= 0')
        check(p['resolution'] >= 0, 'resolution', p['resolution'], '>= 0')
        check(p['cell_size'] >= 0, 'cell_size', p['cell_size'], '>= 0')
        check(p['episode_steps'] >= 1, 'episode_steps', p['episode_steps'], '>= 1')
        check(p['step_period'] > 0, 'step_period', p['step_period'], '> 0')
        check(p['action_timeout'] > 0, 'action_timeout', p['action_timeout'], '> 0')
        check(p['mode'] in ('lockstep', 'realtime'), 'mode', p['mode'],
              "'lockstep' or 'realtime'")
        check(0 < p['resend_period'], 'resend_period', p['resend_period'], '> 0')
        check(p['rate_hz'] > 0, 'rate_hz', p['rate_hz'], '> 0')
        check(p['max_rate_hz'] >= 0, 'max_rate_hz', p['max_rate_hz'], '>= 0')
        check(p['episodes'] >= 0, 'episodes', p['episodes'], '>= 0')
        check(p['episode_dc_timeout'] >= 0, 'episode_dc_timeout', p['episode_dc_timeout'],
              '>= 0')
        self.p = p
        try:
            self.world = load_world(p['map'], p['cell_size'])
        except WorldError as exc:
            raise ParameterError(f"parameter 'map' = {p['map']!r}: {exc}") from exc
        resolution, origin = self._placement(p)
        self.config = GameConfig(map=p['map'], cell_size=p['cell_size'], n_agents=p['n_agents'],
                                 n_objects=p['n_objects'], episode_steps=p['episode_steps'])
        try:
            self.game = core_game.Game(self.world, self.config, n_envs=1, seed=p['seed'])
        except ValueError as exc:
            raise ParameterError(f'game parameters rejected: {exc}') from exc
        self.n = p['n_agents']
        self.info = cv.make_info(self.world.shape, resolution, origin)
        self.frame = p['frame_id']
        self.period_ns = cv.step_to_ns(1, p['step_period'])
        self.dcs = np.ones((self.n,) + self.world.shape, dtype=bool)
        self.dc_received = [False] * self.n
        self.counters = collections.Counter()

        self.pub_map = self.create_publisher(OccupancyGrid, 'map', qos.LATCHED)
        self.pub_objects = self.create_publisher(OccupancyGrid, 'objects', qos.STATE)
        self.pub_poses = self.create_publisher(PoseArray, 'agents/poses', qos.STATE)
        self.pub_clock = self.create_publisher(Clock, 'clock', qos.CLOCK)
        self.pub_episode = self.create_publisher(String, 'sim/episode', qos.EPISODE)
        self.pub_summary = self.create_publisher(EpisodeSummary, 'sim/summary', qos.EPISODE)
        self.pub_odom = [self.create_publisher(Odometry, f'{agent_ns(i)}/odom', qos.STATE)
                         for i in range(self.n)] if p['publish_odom'] else []
        self.goal_subs = [
            self.create_subscription(PoseStamped, f'{agent_ns(i)}/goal_pose',
                                     lambda msg, i=i: self.on_goal(i, msg), qos.STATE)
            for i in range(self.n)]
        self.reported_unknown = set()      # /agent_k/goal_pose topics with k >= n, said once
        self.create_timer(1.0, lambda: report_unknown_agents(self, '/goal_pose', self.n,
                                                             self.reported_unknown))
        for i in range(self.n):
            qos.subscribe_any_durability(self, OccupancyGrid, f'{agent_ns(i)}/dc',
                                         lambda msg, _gid, i=i: self.on_dc(i, msg))
            self.create_subscription(OccupancyGrid, f'{agent_ns(i)}/adc',
                                     lambda msg, i=i: self.on_adc(i, msg), qos.LATCHED)
        self.pub_map.publish(cv.walls_to_msg(self.world.walls, self.info, frame_id=self.frame))

        self.global_step = 0          # k of the state on the graph
        self.episodes_done = 0
        self.running = False
        self.finished = False
        self.goals = [None] * self.n  # lockstep: action (int) or 'hold' per agent for state k
        self.answered = [-1] * self.n  # stamp (ns) of each agent's last accepted goal
        self.latest_goal = [None] * self.n  # realtime: (stamp_ns, PoseStamped)
        self.started_at = self.get_clock().now()
        self.startup_timer = self.create_timer(0.05, self.check_startup)
        self.timeout_timer = None
        self.pace_timer = None
        self.adc_seen = [None] * self.n     # the manager's ADCs, (X, Y) float32
        self.adc_expected = None            # ADCs of the sim's DCs while they are awaited
        self.dc_changed_at = 0.0
        self.held_since = None              # a computed state waiting for the ADCs / DCs
        self.awaiting_dcs = set()           # episode_dcs: agents whose new DC has not come
        self.episode_stepping = False       # state 0 of the episode is on the graph
        self.deadline = 0.0           # lockstep: monotonic time when late agents hold
        self.state_published_at = 0.0
        self.tick_timer = None
        self.get_logger().info(
            f'map {self.world.name!r} {self.world.width} x {self.world.height}, '
            f"{self.n} agents, seed {p['seed']}, {p['mode']}, waiting for policies and DCs")

    # -- start-up --------------------------------------------------------------------------

    def _placement(self, p) -> tuple[float, tuple[float, float]]:
        """(resolution, origin) of /map: the parameters for ASCII maps, the map's otherwise."""
        world = self.world
        if not world.from_map_server:
            return p['resolution'] or 1.0, (p['origin_x'], p['origin_y'])
        if p['resolution'] and abs(p['resolution'] - world.resolution) > 1e-9:
            raise ParameterError(f"parameter 'resolution' = {p['resolution']}: a map_server map's "
                                 f'cells are cell_size = {world.resolution} m')
        if (p['origin_x'], p['origin_y']) != (0.0, 0.0):
            raise ParameterError(f"parameters 'origin_x' / 'origin_y': a map_server map's "
                                 f'origin is its own ({world.origin[0]}, {world.origin[1]})')
        return world.resolution, world.origin

    def missing(self) -> list[str]:
        """What state 0 still waits for: a matched policy and a DC per agent."""
        out = []
        for i in range(self.n):
            if self.goal_subs[i].get_publisher_count() == 0:
                out.append(f'{agent_ns(i)} policy')
            if not self.dc_received[i]:
                out.append(f'{agent_ns(i)} DC')
        # Policies composed in one process share one subscription per state topic, so one
        # matched reader may serve every agent; a policy matched later gets the re-sent state.
        for pub, topic in ((self.pub_objects, '/objects'), (self.pub_poses, '/agents/poses')):
            if pub.get_subscription_count() == 0:
                out.append(f'a subscriber of {topic}')
        return out

    def check_startup(self) -> None:
        missing = self.missing()
        waited = (self.get_clock().now() - self.started_at).nanoseconds * 1e-9
        if missing and waited < self.p['startup_timeout']:
            return
        if missing:
            self.get_logger().warning(f'starting after {waited:.1f} s without: '
                                      f'{", ".join(missing)} (missing DCs are entire)')
        self.startup_timer.cancel()
        self.start_episode()
        if self.p['mode'] == 'lockstep':
            period = min(self.p['resend_period'], self.p['action_timeout'])
            self.timeout_timer = self.create_timer(period, self.on_timeout)
            if self.p['max_rate_hz'] > 0:
                self.pace_timer = self.create_timer(1.0 / self.p['max_rate_hz'], self.on_pace)
        else:
            self.tick_timer = self.create_timer(1.0 / self.p['rate_hz'], self.on_tick)
        self.publish_state()
        # State 0 waits longer: a policy may still be waiting for its latched DC.
        self.deadline = time.monotonic() + max(FIRST_STATE_TIMEOUT, self.p['action_timeout'])

    # -- episodes --------------------------------------------------------------------------

    def start_episode(self) -> None:
        self.game.reset(self.dcs[None])
        self.running = True
        self.stats = {
            'reward': np.zeros(self.n, np.float64),
            'objects': np.zeros(self.n, np.int64),
            'objects_in_dc': np.zeros(self.n, np.int64),
            'collisions': np.zeros(self.n, np.int64),
            'late': np.zeros(self.n, np.int64),
            'rejected': np.zeros(self.n, np.int64),
            'holds': np.zeros(self.n, np.int64),
            'collections': [],
            'trajectory': [self.game.positions[0].tolist()],
            'actions': [],
            'latency_ms': [[] for _ in range(self.n)],
            'dc_changes': np.zeros(self.n, np.int64),
            'dc_change_steps': [],
            'started': time.monotonic(),
        }
        self.episode_stepping = False
        if self.episodes_done > 0 and self.p['episode_dcs'] and self.p['mode'] == 'lockstep':
            self.awaiting_dcs = set(range(self.n))

    def end_episode(self) -> None:
        s = self.stats
        summary = {
            'episode': self.episodes_done,
            'steps': int(self.game.t),
            'seed': self.p['seed'],
            'map': self.world.name,
            'objects': s['objects'],
            'objects_total': int(s['objects'].sum()),
            'objects_in_dc': s['objects_in_dc'],
            'reward': s['reward'],
            'reward_total': float(s['reward'].sum()),
            'collisions': s['collisions'],
            'late': s['late'],
            'rejected': s['rejected'],
            'holds': s['holds'],
            'dc_changes': s['dc_changes'],
            'dc_change_steps': s['dc_change_steps'],
            'collections': s['collections'],
            'counters': dict(self.counters),
            'wall_s': round(time.monotonic() - s['started'], 4),
            'next_episode_stamp_ns': self.state_stamp_ns(),   # state 0 of the next episode
            'decision_latency_ms': latency_summary(
                [v for agent in s['latency_ms'] for v in agent]),
        }
        if self.p['record_trajectory']:
            summary['trajectory'] = s['trajectory']
            summary['actions'] = s['actions']
        if self.p['record_latency']:
            summary['latency_ms'] = s['latency_ms']
        self.pub_episode.publish(cv.episode_to_msg(summary))
        self.pub_summary.publish(cv.episode_summary_msg(
            summary, cv.ns_to_stamp(summary['next_episode_stamp_ns'])))
        self.get_logger().info(
            f"episode {self.episodes_done}: objects {summary['objects_total']} "
            f"{s['objects'].tolist()}, reward {summary['reward_total']:.0f}, "
            f"late {int(s['late'].sum())}, rejected {int(s['rejected'].sum())}")
        self.episodes_done += 1
        self.running = False
        if self.p['episodes'] and self.episodes_done >= self.p['episodes']:
            self.finished = True
            self.get_logger().info(f'played {self.episodes_done} episodes; stepping stops')
            if self.p['exit_when_done']:
                # 1 s for the latched /sim/episode to reach its readers, then a clean exit
                self.exit_timer = self.create_timer(1.0, self.exit_now)
            return
        self.start_episode()

    def exit_now(self) -> None:
        self.exit_timer.cancel()
        self.get_logger().info('exit_when_done: ending the sim')
        self.context.try_shutdown()      # the executor stops; main() exits 0

    # -- state out -------------------------------------------------------------------------

    def state_stamp_ns(self) -> int:
        return self.global_step * self.period_ns

    def publish_state(self, resend: bool = False) -> None:
        """Publish state k; a resend (same stamp) recovers a sample lost in discovery."""
        stamp = cv.ns_to_stamp(self.state_stamp_ns())
        self.episode_stepping = True
        if not resend:
            self.goals = [None] * self.n
            self.deadline = time.monotonic() + self.p['action_timeout']
            self.state_published_at = time.perf_counter()
        self.pub_clock.publish(Clock(clock=stamp))
        positions = self.game.positions[0]
        self.pub_objects.publish(cv.objects_to_msg(self.game.objects[0], self.info, stamp,
                                                   self.frame))
        self.pub_poses.publish(cv.positions_to_pose_array(positions, self.info, stamp,
                                                          self.frame))
        for i, pub in enumerate(self.pub_odom):
            pub.publish(cv.odometry_msg(positions[i], self.info, stamp,
                                        f'{agent_ns(i)}/base_link', self.frame))
        if self.timeout_timer is not None:
            self.timeout_timer.reset()

    # -- goals in --------------------------------------------------------------------------

    def reject(self, i: int, kind: str, detail: str) -> None:
        if self.running:
            self.stats['rejected'][i] += 1
        log_limited(self, f'goal_{kind}', f'rejected goal of {agent_ns(i)}: {detail}; the '
                    'agent holds still', level='warning')

    def goal_to_action(self, i: int, msg: PoseStamped):
        """The action of a goal for state k, 'hold', or None (rejected and logged)."""
        try:
            cell = cv.goal_to_cell(msg, self.info, self.frame)
        except cv.ConversionError as exc:
            self.reject(i, 'malformed', str(exc))
            return None
        here = self.game.positions[0, i]
        if tuple(cell) == tuple(here):
            self.counters['goal_hold'] += 1
            return 'hold'
        action = core_game.action_between(here, cell)
        if action is None:
            self.reject(i, 'not_adjacent', f"cell {tuple(cell)} is not adjacent to the agent's "
                        f'cell {tuple(int(v) for v in here)}')
        return action

    def on_goal(self, i: int, msg: PoseStamped) -> None:
        if not self.running:
            self.counters['goal_while_stopped'] += 1     # before state 0 or after the last
            return
        stamp = cv.stamp_to_ns(msg.header.stamp)
        now = self.state_stamp_ns()
        if stamp > now:
            self.reject(i, 'future', f'stamp {stamp * 1e-9:.3f} s is after the current state '
                        f'{now * 1e-9:.3f} s')
            return
        if self.p['mode'] == 'realtime':
            if stamp < now - self.period_ns:
                self.reject(i, 'stale', f'stamp {stamp * 1e-9:.3f} s is older than the last '
                            f'two states ({now * 1e-9:.3f} s)')
                return
            self.latest_goal[i] = msg
            return
        if stamp == self.answered[i]:
            self.counters['goal_duplicate'] += 1   # a repeated answer to a re-published state
            return
        if stamp < now:
            self.reject(i, 'stale', f'stamp {stamp * 1e-9:.3f} s is before the current state '
                        f'{now * 1e-9:.3f} s')
            return
        # Decision latency: state k first published -> its goal received (this callback).
        self.stats['latency_ms'][i].append(
            round((time.perf_counter() - self.state_published_at) * 1e3, 3))
        action = self.goal_to_action(i, msg)
        self.goals[i] = 'hold' if action is None else action
        self.answered[i] = stamp
        if self.pace_timer is None and all(g is not None for g in self.goals):
            self.advance()

    def on_pace(self) -> None:
        """max_rate_hz: step at most once per tick, once every goal is in."""
        if self.held_since is not None:
            self.release_held_state()
            return
        if self.running and all(g is not None for g in self.goals):
            self.advance()

    def on_timeout(self) -> None:
        if not self.running or self.p['mode'] != 'lockstep':
            return
        if self.held_since is not None:
            self.release_held_state()  # adc_settle may have passed
            return
        if all(g is not None for g in self.goals):
            return                     # every goal is in; max_rate_hz pacing steps
        if time.monotonic() < self.deadline:
            self.counters['state_resent'] += 1
            self.publish_state(resend=True)
            return
        late = [i for i, g in enumerate(self.goals) if g is None]
        for i in late:
            self.stats['late'][i] += 1
            log_limited(self, 'late', f'{agent_ns(i)} sent no goal for state '
                        f"{self.state_stamp_ns() * 1e-9:.3f} s within {self.p['action_timeout']} "
                        's: it holds still', level='warning')
            self.goals[i] = 'hold'
        self.advance()

    def on_tick(self) -> None:
        if not self.running:
            return
        for i in range(self.n):
            msg, self.latest_goal[i] = self.latest_goal[i], None
            if msg is None:
                self.counters['late'] += 1
                self.stats['late'][i] += 1
                self.goals[i] = 'hold'
            else:
                action = self.goal_to_action(i, msg)
                self.goals[i] = 'hold' if action is None else action
        self.advance()

    # -- dynamics --------------------------------------------------------------------------

    def advance(self) -> None:
        """Step the game with the collected goals and publish the next state."""
        hold = np.array([g == 'hold' for g in self.goals])
        actions = np.array([core_game.HOLD if g == 'hold' else g for g in self.goals],
                           dtype=np.int64)
        self.stats['holds'] += hold
        self.goals = [None] * self.n
        result = self.game.step(actions[None])
        s = self.stats
        s['reward'] += result.rewards[0]
        s['objects'] += result.collected[0]
        s['objects_in_dc'] += result.collected_in_dc[0]
        s['collisions'] += result.collided[0]
        for i in np.flatnonzero(result.collected[0]):
            x, y = result.positions[0, i]
            s['collections'].append([int(i), int(x), int(y), bool(result.collected_in_dc[0, i])])
        if self.p['record_trajectory']:
            s['trajectory'].append(result.positions[0].tolist())
            s['actions'].append(actions.tolist())
        self.global_step += 1
        if result.done:
            self.end_episode()
            if self.finished:
                self.goals = [None] * self.n
                self.pub_clock.publish(Clock(clock=cv.ns_to_stamp(self.state_stamp_ns())))
                return
        if self.dcs_behind() or self.adcs_behind():
            self.held_since = time.monotonic()   # on_dc / on_adc / on_timeout publish it
            return
        self.publish_state()

    # -- DCs and ADCs in -------------------------------------------------------------------

    def dcs_behind(self) -> bool:
        """episode_dcs: True until every agent's DC for the new episode has arrived, for at most
        `episode_dc_timeout` s (and never without a DC publisher)."""
        if not self.awaiting_dcs:
            return False
        if self.count_publishers(f'/{agent_ns(0)}/dc') == 0:
            self.awaiting_dcs = set()          # nobody assigns DCs: nothing to wait for
            return False
        if time.monotonic() - self.stats['started'] > self.p['episode_dc_timeout']:
            self.counters['episode_dc_timeout'] += 1
            missing = ', '.join(agent_ns(i) for i in sorted(self.awaiting_dcs))
            self.get_logger().warning(
                f"no new DC for {missing} within {self.p['episode_dc_timeout']} s of the "
                f"episode's start; going on with the last ones (episode_dc_timeout "
                f"#{self.counters['episode_dc_timeout']})")
            self.awaiting_dcs = set()
            return False
        return True

    def adcs_behind(self) -> bool:
        """Lockstep: after a DC change, True until the manager's ADCs match it (every agent
        then sees the new ADC with the next state), for at most `adc_settle` s."""
        if self.adc_expected is None or self.p['mode'] != 'lockstep':
            return False
        if self.count_publishers(f'/{agent_ns(0)}/adc') == 0:
            self.adc_expected = None           # no manager: nothing to wait for
            return False
        if all(seen is not None and np.array_equal(seen, want)
               for seen, want in zip(self.adc_seen, self.adc_expected)):
            self.adc_expected = None
            return False
        if time.monotonic() - self.dc_changed_at > self.p['adc_settle']:
            self.counters['adc_settle_timeout'] += 1
            self.get_logger().warning(
                f"the ADCs did not follow a DC change within {self.p['adc_settle']} s; going on "
                f"(adc_settle_timeout #{self.counters['adc_settle_timeout']})")
            self.adc_expected = None
            return False
        return True

    def release_held_state(self) -> None:
        if self.held_since is not None and not self.dcs_behind() and not self.adcs_behind():
            self.held_since = None
            self.publish_state()

    def on_adc(self, i: int, msg: OccupancyGrid) -> None:
        try:
            self.adc_seen[i] = cv.msg_to_adc(msg, self.info, f'ADC on /{agent_ns(i)}/adc')
        except cv.ConversionError:
            return                       # the policies report bad ADCs
        self.release_held_state()

    def on_dc(self, i: int, msg: OccupancyGrid) -> None:
        dc = accept_dc(self, i, msg, self.info, self.frame)
        if dc is None:
            return
        changed = not np.array_equal(self.dcs[i], dc)
        self.dcs[i] = dc
        self.dc_received[i] = True
        self.game.set_dcs(self.dcs[None])
        if changed and self.running:
            self.adc_expected = aggregate_adc(self.dcs)
            self.dc_changed_at = time.monotonic()
            if self.episode_stepping:
                self.stats['dc_changes'][i] += 1
                self.stats['dc_change_steps'].append([i, int(self.game.t)])
        if self.awaiting_dcs:
            self.awaiting_dcs.discard(i)
            self.release_held_state()


def main(args=None):
    spin_single_node(SimNode, 'sim', args)


if __name__ == '__main__':
    main()
