"""`sim`: the object collection game (core Game, B = 1) as a ROS 2 node.

Publishes /clock, latched /map, /objects, /agents/poses, /agent_i/odom, /sim/episode (JSON) and
/sim/summary (sfda_ros/EpisodeSummary, the same episode as fields) and, with markers:=true,
/sim/markers (the viz node's MarkerArray, built here at markers_rate_hz);
consumes /agent_i/goal_pose and /agent_i/dc (the DC decides the reward). All game rules live in
sfda_ros.core.game; this node only moves messages in and out.

The protocol - lockstep (default, reproducible) or realtime stepping, which goals count, the
re-sends, deadlines, DC / ADC holds and episode statistics - is sfda_ros.core.sim_protocol's
SimProtocol, without rclpy; this node converts messages and runs its timers. In short: state k
(stamped k * step_period) is published and re-published every `resend_period` until every
agent's goal stamped k has arrived or `action_timeout` has passed (late agents hold still).
A goal is a point in a cell adjacent to the agent's cell (the move) or on its own cell (an
explicit hold); a malformed, non-adjacent, stale or future goal is rejected with a counter and
a rate-limited log line. `dc_changes` in /sim/episode counts the DC changes that took effect
during an episode's steps.
"""

from __future__ import annotations

import dataclasses
import time

from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry
import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from sfda_ros.core import game as core_game
from sfda_ros.core.config import GameConfig
from sfda_ros.core.protocol import agent_ns, Log
from sfda_ros.core.sim_protocol import EpisodeDone, Finished, PublishClock, PublishState
from sfda_ros.core.sim_protocol import SimProtocol, SimSettings
from sfda_ros.core.world import load_world, WorldError
from sfda_ros.msg import EpisodeSummary
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos
from sfda_ros.ros.intake import accept_dc, report_unknown_agents, subscribe_any_durability
from sfda_ros.ros.logs import log_line
from sfda_ros.ros.markers import StateMarkers
from sfda_ros.ros.parameters import check, declare, ParameterError
from sfda_ros.ros.process import spin_single_node

_GAME = GameConfig()
_SIM = SimSettings()

PARAMETERS = {
    'map': (_GAME.map, 'map name in config/maps/, an ASCII map YAML path or a nav2 map_server '
                       'YAML (PGM / PNG image)'),
    'cell_size': (0.0, 'map_server maps: metres per game cell (0: one cell per image pixel)'),
    'n_agents': (_GAME.n_agents, 'N, number of agents (namespaces agent_0..agent_{N-1})'),
    'n_objects': (_GAME.n_objects, 'objects kept in the world'),
    'episode_steps': (_GAME.episode_steps, 'H, steps per episode'),
    'seed': (_SIM.seed, 'game seed (objects, contests); the same seed and policy replay exactly'),
    'episodes': (_SIM.episodes, 'episodes to play, then stop stepping (0: forever)'),
    'step_period': (_SIM.step_period, 'sim seconds per step (/clock advances by this each step)'),
    'action_timeout': (_SIM.action_timeout, 'lockstep: wall seconds to wait for goals before '
                                            'late agents hold'),
    'resend_period': (_SIM.resend_period, 'lockstep: re-publish an unanswered state every this '
                                          'many seconds'),
    'adc_settle': (_SIM.adc_settle, 'lockstep: after a DC change, hold the next state up to this '
                                    "many seconds until the manager's ADCs match"),
    'episode_dcs': (_SIM.episode_dcs, 'lockstep: DCs are re-assigned after every episode (manager '
                                      'scenario random, or cycle_cases): state 0 of each episode '
                                      "waits for every agent's new DC and the matching ADCs"),
    'episode_dc_timeout': (_SIM.episode_dc_timeout, 'lockstep: at most this many wall seconds '
                                                    'for episode_dcs'),
    'startup_timeout': (_SIM.startup_timeout, 'wall seconds to wait for every policy and DC '
                                              'before state 0'),
    'mode': (_SIM.mode, "'lockstep' (reproducible) or 'realtime' (steps at rate_hz)"),
    'rate_hz': (10.0, 'realtime: steps per wall second'),
    'max_rate_hz': (_SIM.max_rate_hz, 'lockstep: at most this many steps per wall second (0: no '
                                      'limit)'),
    'resolution': (0.0, 'ASCII maps: metres per cell of /map (0: 1.0); map_server maps: the '
                        'cell size'),
    'origin_x': (0.0, 'ASCII maps: map frame x of the corner of cell (0, 0); map_server maps: '
                      "the map's origin"),
    'origin_y': (0.0, 'ASCII maps: map frame y of the corner of cell (0, 0)'),
    'frame_id': (cv.MAP_FRAME, 'frame of every grid and pose'),
    'publish_odom': (True, 'publish /agent_i/odom every step'),
    'record_trajectory': (_SIM.record_trajectory, "add every step's positions and actions to "
                                                  '/sim/episode'),
    'record_latency': (_SIM.record_latency, 'lockstep: add every decision latency (ms) to '
                                            '/sim/episode'),
    'wait_for_recorder': (False, 'state 0 also waits for /record/ready (the record node has '
                                 'matched the state and goal publishers) and for every state '
                                 'reader to be matched: a recording from the first state '
                                 '(bringup --record sets it)'),
    'markers': (False, 'publish the team as visualization_msgs/MarkerArray on /sim/markers, as '
                       'the viz node does but from the game itself (no extra process takes '
                       'every state)'),
    'markers_rate_hz': (10.0, 'with markers: at most this many MarkerArrays per wall second '
                              '(0: every state)'),
    'markers_trail_steps': (10, 'with markers: collections stay visible for this many states'),
    'exit_when_done': (False, 'with episodes > 0: end the process (exit 0) 1 s after the last '
                              'episode (the launch file then ends the launch)'),
}


class SimNode(Node):
    """The game as a node: a thin adapter around core.sim_protocol.SimProtocol."""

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
        check(p['markers_rate_hz'] >= 0, 'markers_rate_hz', p['markers_rate_hz'], '>= 0')
        check(p['markers_trail_steps'] >= 1, 'markers_trail_steps', p['markers_trail_steps'],
              '>= 1')
        check(p['episode_dc_timeout'] >= 0, 'episode_dc_timeout', p['episode_dc_timeout'],
              '>= 0')
        self.p = p
        try:
            self.world = load_world(p['map'], p['cell_size'])
        except WorldError as exc:
            raise ParameterError(f"parameter 'map' = {p['map']!r}: {exc}") from exc
        resolution, origin = self._placement(p)
        config = GameConfig(map=p['map'], cell_size=p['cell_size'], n_agents=p['n_agents'],
                            n_objects=p['n_objects'], episode_steps=p['episode_steps'])
        try:
            game = core_game.Game(self.world, config, n_envs=1, seed=p['seed'])
        except ValueError as exc:
            raise ParameterError(f'game parameters rejected: {exc}') from exc
        settings = SimSettings(**{f.name: p[f.name] for f in dataclasses.fields(SimSettings)})
        self.n = p['n_agents']
        self.protocol = SimProtocol(
            game, settings, self.world.name,
            has_dc_publisher=lambda: self.count_publishers(f'/{agent_ns(0)}/dc') > 0,
            has_adc_publisher=lambda: self.count_publishers(f'/{agent_ns(0)}/adc') > 0)
        self.counters = self.protocol.counters   # the nodes' own counts land in the summary
        # map_load_time: when this sim started, naming its run in /map and /objects (a
        # restarted sim's states start at stamp 0 again; policies follow the new run)
        self.info = cv.make_info(self.world.shape, resolution, origin, time.time_ns())
        self.frame = p['frame_id']

        self.pub_map = self.create_publisher(OccupancyGrid, 'map', qos.LATCHED)
        self.pub_objects = self.create_publisher(OccupancyGrid, 'objects', qos.STATE)
        self.pub_poses = self.create_publisher(PoseArray, 'agents/poses', qos.STATE)
        self.pub_clock = self.create_publisher(Clock, 'clock', qos.CLOCK)
        self.pub_episode = self.create_publisher(String, 'sim/episode', qos.EPISODE)
        self.pub_summary = self.create_publisher(EpisodeSummary, 'sim/summary', qos.SUMMARY)
        self.markers = self.pub_markers = None
        if p['markers']:
            self.markers = StateMarkers(p['markers_trail_steps'], p['markers_rate_hz'])
            self.pub_markers = self.create_publisher(MarkerArray, 'sim/markers', qos.STATE)
            self.marked_stamp = None             # the last state the trail took
            self.goal_cells = np.full((self.n, 2), -1, dtype=np.int64)
        self.pub_odom = [self.create_publisher(Odometry, f'{agent_ns(i)}/odom', qos.STATE)
                         for i in range(self.n)] if p['publish_odom'] else []
        self.goal_subs = [
            self.create_subscription(PoseStamped, f'{agent_ns(i)}/goal_pose',
                                     lambda msg, i=i: self.on_goal(i, msg), qos.STATE)
            for i in range(self.n)]
        self.recorder_ready = False        # wait_for_recorder: /record/ready arrived
        if p['wait_for_recorder']:
            self.create_subscription(String, '/record/ready', self.on_recorder_ready,
                                     qos.LATCHED)
        self.reported_unknown = set()      # /agent_k/goal_pose topics with k >= n, said once
        self.create_timer(1.0, lambda: report_unknown_agents(self, '/goal_pose', self.n,
                                                             self.reported_unknown))
        for i in range(self.n):
            subscribe_any_durability(self, OccupancyGrid, f'{agent_ns(i)}/dc',
                                     lambda msg, i=i: self.on_dc(i, msg))
            self.create_subscription(OccupancyGrid, f'{agent_ns(i)}/adc',
                                     lambda msg, i=i: self.on_adc(i, msg), qos.LATCHED)
        self.pub_map.publish(cv.walls_to_msg(self.world.walls, self.info, frame_id=self.frame))

        self.started_at = time.monotonic()
        self.startup_timer = self.create_timer(0.05, self.check_startup)
        self.timeout_timer = None
        self.exit_timer = None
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

    def missing_on_graph(self) -> list[str]:
        """What state 0 waits for on the graph: a matched policy per agent, state readers."""
        out = [f'{agent_ns(i)} policy' for i in range(self.n)
               if self.goal_subs[i].get_publisher_count() == 0]
        # Policies composed in one process share one subscription per state topic, so one
        # matched reader may serve every agent; a policy matched later gets the re-sent state.
        for pub, topic in ((self.pub_objects, '/objects'), (self.pub_poses, '/agents/poses')):
            if pub.get_subscription_count() == 0:
                out.append(f'a subscriber of {topic}')
        if self.p['wait_for_recorder']:
            # the recorder says when it has matched this sim's and every policy's publishers;
            # then every reader on the graph must be matched by the state writers too
            if not self.recorder_ready:
                out.append('the record node (/record/ready)')
            for pub, topic in ((self.pub_objects, '/objects'),
                               (self.pub_poses, '/agents/poses')):
                if pub.get_subscription_count() < len(self.get_subscriptions_info_by_topic(
                        topic)):
                    out.append(f'every reader of {topic} matched')
        return out

    def on_recorder_ready(self, msg: String) -> None:
        if not self.recorder_ready:
            self.recorder_ready = True
            self.get_logger().info(f'the record node is ready: {msg.data}')

    def check_startup(self) -> None:
        now = time.monotonic()
        out = self.protocol.try_start(now, now - self.started_at, self.missing_on_graph())
        if not self.protocol.started:
            return
        self.startup_timer.cancel()
        p = self.p
        if p['mode'] == 'lockstep':
            period = min(p['resend_period'], p['action_timeout'])
            self.timeout_timer = self.create_timer(period, lambda: self.call('on_timeout'))
            if p['max_rate_hz'] > 0:
                self.create_timer(1.0 / p['max_rate_hz'], lambda: self.call('on_pace'))
        else:
            self.create_timer(1.0 / p['rate_hz'], lambda: self.call('on_tick'))
        self.emit(out)

    # -- protocol outputs ------------------------------------------------------------------

    def call(self, event: str, *args) -> None:
        """Run a protocol event with the wall time and carry out what it returns."""
        self.emit(getattr(self.protocol, event)(*args, time.monotonic()))

    def emit(self, outputs) -> None:
        for item in outputs:
            if isinstance(item, PublishState):
                self.publish_state(item.stamp_ns)
            elif isinstance(item, PublishClock):
                self.pub_clock.publish(Clock(clock=cv.ns_to_stamp(item.stamp_ns)))
            elif isinstance(item, EpisodeDone):
                stamp = cv.ns_to_stamp(item.summary['next_episode_stamp_ns'])
                self.pub_episode.publish(cv.episode_to_msg(item.summary))
                self.pub_summary.publish(cv.episode_summary_msg(item.summary, stamp))
            elif isinstance(item, Finished) and self.p['exit_when_done']:
                # 1 s for the latched /sim/episode to reach its readers, then a clean exit
                self.exit_timer = self.create_timer(1.0, self.exit_now)
            elif isinstance(item, Log):
                log_line(self, item)

    def exit_now(self) -> None:
        self.exit_timer.cancel()
        self.get_logger().info('exit_when_done: ending the sim')
        self.context.try_shutdown()      # the executor stops; main() exits 0

    def publish_state(self, stamp_ns: int) -> None:
        """The game's state (a re-send has the same stamp: it recovers a sample lost in
        discovery); the re-send timer counts from here."""
        stamp = cv.ns_to_stamp(stamp_ns)
        game = self.protocol.game
        self.pub_clock.publish(Clock(clock=stamp))
        positions = game.positions[0]
        self.pub_objects.publish(cv.objects_to_msg(game.objects[0], self.info, stamp,
                                                   self.frame))
        self.pub_poses.publish(cv.positions_to_pose_array(positions, self.info, stamp,
                                                          self.frame))
        for i, pub in enumerate(self.pub_odom):
            pub.publish(cv.odometry_msg(positions[i], self.info, stamp,
                                        f'{agent_ns(i)}/base_link', self.frame))
        if self.markers is not None:
            self.publish_markers(stamp_ns, stamp)
        if self.timeout_timer is not None:
            self.timeout_timer.reset()

    def publish_markers(self, stamp_ns: int, stamp) -> None:
        """markers:=true: the trail takes each new state (not a re-send); a MarkerArray goes
        out at most markers_rate_hz times a second."""
        game = self.protocol.game
        positions = game.positions[0]
        if stamp_ns != self.marked_stamp:
            self.marked_stamp = stamp_ns
            self.markers.add_state(positions, game.objects[0].copy())
        if self.markers.due(time.monotonic()):
            self.pub_markers.publish(self.markers.build(
                self.info, positions, self.goal_cells, list(self.protocol.dcs), self.frame,
                stamp))

    # -- inputs ----------------------------------------------------------------------------

    def on_goal(self, i: int, msg: PoseStamped) -> None:
        try:
            cell, error = cv.goal_to_cell(msg, self.info, self.frame), None
        except cv.ConversionError as exc:
            cell, error = None, str(exc)
        if cell is not None and self.markers is not None:
            self.goal_cells[i] = cell
        self.call('on_goal', i, cv.stamp_to_ns(msg.header.stamp), cell, error)

    def on_adc(self, i: int, msg: OccupancyGrid) -> None:
        try:
            adc = cv.msg_to_adc(msg, self.info, f'ADC on /{agent_ns(i)}/adc')
        except cv.ConversionError:
            return                       # the policies report bad ADCs
        self.call('on_adc', i, adc)

    def on_dc(self, i: int, msg: OccupancyGrid) -> None:
        dc = accept_dc(self, i, msg, self.info, self.frame)
        if dc is not None:
            self.call('on_dc', i, dc)


def main(args=None):
    spin_single_node(SimNode, 'sim', args)


if __name__ == '__main__':
    main()
