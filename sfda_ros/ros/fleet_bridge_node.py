"""`fleet_bridge`: real robots (or stand-ins) in place of `sim`, for the same policies and manager.

    ros2 run sfda_ros fleet_bridge --ros-args -p fleet:=config/fleet.yaml \
        -p map:=facility.yaml -p cell_size:=0.5

- The map: a nav2 map_server YAML (`map`), or a live nav_msgs/OccupancyGrid on `map_topic`
  (the map_server's output remapped off /map), tiled at `cell_size` (core/maps.py: a cell is
  free only if every pixel it overlaps is free). Published latched on /map at the cell size
  (resolution = cell size, origin = the map's origin): what the policies and the manager read.
- Robots (config/fleet.yaml, core/fleet.py): each robot's pose (nav_msgs/Odometry or AMCL's
  geometry_msgs/PoseWithCovarianceStamped, map frame) becomes its game cell. When a robot has
  no goal, reached its goal cell or its goal timed out (`goal_timeout`), the bridge publishes
  a state (/objects + /agents/poses, stamped now) and forwards the answer of that robot's
  policy (/agent_i/goal_pose: the next cell) to the robot as a geometry_msgs/PoseStamped on
  its goal topic (nav2's `goal_pose`). A robot without a pose for `pose_timeout` is skipped
  until it reports again; the others go on.
- Before each state, /fleet/asking (sfda_ros/DecisionRequest) names the agents whose robots
  wait for a decision on it (the other robots' policies skip that state) and the goal cells
  of the robots driving, which a network policy then does not pick while it has another
  move (a goal onto one would be refused as blocked).
- Tasks: the latest geometry_msgs/PoseArray on `tasks_topic` is the set of open tasks (one
  per cell); a task is done when a robot's pose is in its cell. /objects shows the open ones.
- /fleet/status (sfda_ros/FleetStatus, every `status_period` s): per robot its cell, state,
  tasks done (inside its DC), goals sent and timed out; open tasks; the goal latency (pose that
  reached a goal in -> next goal out, ms), of all goals and of the first answers (no hold,
  blocked or wall answer refused before, each of which makes the robot wait 0.2 s by the
  game's rule); the counters of refused input.

Bad input gets a rate-limited log line and a counter and is dropped: a pose in another frame
or outside the map, a task off the map or on a wall, a malformed goal or DC; a missing or
broken fleet / map file stops the node at start with one line (exit 2).
"""

from __future__ import annotations

import collections
import math
import time

from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry
import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from sfda_ros.core import maps
from sfda_ros.core.fleet import FleetError, FleetTracker, GoalVerdict, load_fleet, PoseEvent
from sfda_ros.core.protocol import agent_ns
from sfda_ros.core.world import load_world, WorldError
from sfda_ros.msg import DecisionRequest, FleetStatus, RobotStatus
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos
from sfda_ros.ros.cdr import pose_array_to_cdr, pose_from_cdr, UnknownEncoding
from sfda_ros.ros.intake import accept_dc, report_unknown_agents, subscribe_any_durability
from sfda_ros.ros.logs import log_limited
from sfda_ros.ros.parameters import check, declare, ParameterError
from sfda_ros.ros.process import spin_nodes

PARAMETERS = {
    'fleet': ('fleet', 'fleet YAML: robots, their pose / goal topics and agent ids'),
    'map': ('', 'nav2 map_server YAML of the facility (empty: tile the live map_topic)'),
    'map_topic': ('', 'a live nav_msgs/OccupancyGrid to tile instead of a map file'),
    'cell_size': (0.5, 'metres per game cell'),
    'free_thresh': (0.25, 'map_topic: occupancy (0..1) at or below which a pixel is free'),
    'rate_hz': (20.0, 'checks per second for stale robots, timed-out goals and re-asks'),
    'resend_period': (0.5, 's: re-publish the state while a robot waits for its decision'),
    'status_period': (1.0, 's between /fleet/status reports'),
}
LATENCY_WINDOW = 2000          # goal latencies kept for /fleet/status


def yaw_quaternion(dx: float, dy: float) -> tuple[float, float]:
    """(z, w) of the quaternion that faces along (dx, dy) (identity for no move)."""
    if dx == 0 and dy == 0:
        return 0.0, 1.0
    yaw = math.atan2(dy, dx)
    return math.sin(yaw / 2), math.cos(yaw / 2)


class FleetBridge(Node):
    """See the module docstring. Its DC readers are on the helper node `dc_readers`: an
    executor spinning the bridge must spin that node too (main() adds both)."""

    def __init__(self, **kwargs):
        super().__init__('fleet_bridge', **kwargs)
        p = declare(self, PARAMETERS)
        for key in ('cell_size', 'rate_hz', 'resend_period', 'status_period'):
            check(math.isfinite(p[key]) and p[key] > 0, key, p[key], '> 0')
        check(0 <= p['free_thresh'] <= 1, 'free_thresh', p['free_thresh'], 'in [0, 1]')
        check(bool(p['map']) != bool(p['map_topic']), 'map', p['map'],
              "exactly one of 'map' (a map_server YAML) or 'map_topic'")
        self.p = p
        try:
            self.fleet = load_fleet(p['fleet'])
        except FleetError as exc:
            raise ParameterError(f"parameter 'fleet' = {p['fleet']!r}: {exc}") from exc
        self.n = self.fleet.n_agents
        self.frame = self.fleet.map_frame
        self.counters = collections.Counter()
        self.latency_ms = collections.deque(maxlen=LATENCY_WINDOW)
        self.first_latency_ms = collections.deque(maxlen=LATENCY_WINDOW)  # no answer refused
        self.reached_at = [None] * self.n        # perf time of the pose that reached a goal
        self.refused = [False] * self.n          # an answer refused since it reached
        self.tracker = None
        self.info = None
        self.reported = set()
        self.last_stamp = 0
        self.pending_tasks = None                # tasks that came before the map

        self.pub_map = self.create_publisher(OccupancyGrid, 'map', qos.LATCHED)
        self.pub_objects = self.create_publisher(OccupancyGrid, 'objects', qos.STATE)
        self.pub_poses = self.create_publisher(PoseArray, 'agents/poses', qos.STATE)
        self.pub_status = self.create_publisher(FleetStatus, 'fleet/status', qos.STATE)
        self.pub_asking = self.create_publisher(DecisionRequest, cv.ASKING_TOPIC.lstrip('/'),
                                                qos.REQUESTS)
        # QoS warnings on the first robot's endpoints only (qos.endpoint_events: each handler
        # costs every wake-up of the executor)
        self.pub_goal = [self.create_publisher(PoseStamped, r.goal_topic, qos.STATE,
                                               event_callbacks=qos.endpoint_events('pub', k == 0))
                         for k, r in enumerate(self.fleet.robots)]
        # The DC readers (two per robot, a message now and then) live on a helper node that the
        # executor waits on once per sweep only (process.make_executor, hot_nodes): they were
        # half of the wait set rclpy builds at each of the bridge's wake-ups (64 robots: 128
        # of 258 subscriptions). A DC is then up to a sweep (0.1 s) late. Like nav2's
        # `<node>_rclcpp_node` helpers it takes no global arguments (a `__node:=` remap would
        # rename it too): its name and namespace follow the bridge's.
        self.dc_readers = Node(f'{self.get_name()}_dc_readers', namespace=self.get_namespace(),
                               context=self.context, use_global_arguments=False,
                               start_parameter_services=False)
        for k, robot in enumerate(self.fleet.robots):
            i = robot.agent
            msg_type = Odometry if robot.pose_type == 'odometry' else PoseWithCovarianceStamped
            events = qos.endpoint_events('sub', k == 0)
            # raw: the pose is read from the bytes (ros/cdr.py), no Python message is built
            self.create_subscription(msg_type, robot.pose_topic,
                                     lambda data, i=i, t=msg_type: self.on_raw_pose(i, data, t),
                                     qos.STATE, event_callbacks=events, raw=True)
            self.create_subscription(PoseStamped, f'{agent_ns(i)}/goal_pose',
                                     lambda msg, i=i: self.on_goal(i, msg), qos.STATE,
                                     event_callbacks=events)
            subscribe_any_durability(self.dc_readers, OccupancyGrid, f'{agent_ns(i)}/dc',
                                     lambda msg, i=i: self.on_dc(i, msg), warn=k == 0)
        subscribe_any_durability(self, PoseArray, self.fleet.tasks_topic,
                                 self.on_tasks)
        if p['map']:
            try:
                world = load_world(p['map'], p['cell_size'])
            except WorldError as exc:
                raise ParameterError(f"parameter 'map' = {p['map']!r}: {exc}") from exc
            if not world.from_map_server:
                raise ParameterError(f"parameter 'map' = {p['map']!r}: expected a map_server "
                                     'YAML (image, resolution, origin), not an ASCII game map')
            self.set_map(world.walls, world.resolution, world.origin)
        else:
            self.create_subscription(OccupancyGrid, p['map_topic'], self.on_live_map,
                                     qos.LATCHED)
        self.create_timer(1.0 / p['rate_hz'], self.on_tick)
        self.create_timer(p['status_period'], self.publish_status)
        self.create_timer(2.0, lambda: report_unknown_agents(self, '/goal_pose', self.n,
                                                             self.reported))
        self.get_logger().info(
            f"fleet of {self.n}: {', '.join(r.name for r in self.fleet.robots)}; "
            + (f"map {p['map']!r}" if p['map'] else f"waiting for a map on {p['map_topic']}"))

    # -- the map ---------------------------------------------------------------------------
    def set_map(self, walls, resolution: float, origin) -> None:
        self.tracker = FleetTracker(self.fleet, walls)
        self.info = cv.make_info(walls.shape, resolution, origin, time.time_ns())  # the run
        self.pub_map.publish(cv.walls_to_msg(walls, self.info, frame_id=self.frame))
        self.get_logger().info(
            f'game grid {walls.shape[0]} x {walls.shape[1]} cells of {resolution:g} m from '
            f'({origin[0]:g}, {origin[1]:g}); waiting for every robot to report a pose')
        if self.pending_tasks is not None:
            self.on_tasks(self.pending_tasks)

    def on_live_map(self, msg: OccupancyGrid) -> None:
        info = msg.info
        try:
            if msg.header.frame_id not in ('', self.frame):
                raise maps.MapError(f'frame {msg.header.frame_id!r}, not {self.frame!r}')
            occupancy = maps.occupancy_from_grid(msg.data, info.width, info.height)
            walls = maps.grid_walls(occupancy, info.resolution, self.p['cell_size'],
                                    self.p['free_thresh'])
        except maps.MapError as exc:
            log_limited(self, 'bad_map', f"rejected the map on {self.p['map_topic']}: {exc}")
            return
        if self.tracker is not None:
            log_limited(self, 'map_ignored', 'a new map arrived while robots are driving; '
                        'restart the bridge to use it', level='warning')
            return
        self.set_map(walls, self.p['cell_size'],
                     (info.origin.position.x, info.origin.position.y))

    # -- robots ------------------------------------------------------------------------------
    def on_raw_pose(self, agent: int, data: bytes, msg_type) -> None:
        """A robot's serialized pose (Odometry or PoseWithCovarianceStamped): its frame and
        position read from the bytes, or from the message for an encoding cdr.py does not
        read."""
        if self.tracker is None:
            return
        try:
            try:
                frame_id, x, y = pose_from_cdr(data, child_frame=msg_type is Odometry)
            except UnknownEncoding:
                msg = deserialize_message(data, msg_type)
                position = msg.pose.pose.position
                frame_id, x, y = msg.header.frame_id, position.x, position.y
        except Exception as exc:  # noqa: BLE001 - unreadable bytes: one line, not a dead bridge
            log_limited(self, 'bad_pose', f'{self.fleet.robots[agent].name}: unreadable pose '
                        f'({exc}); ignored', level='warning')
            return
        self.on_pose(agent, frame_id, x, y)

    def on_pose(self, agent: int, frame_id: str, x: float, y: float) -> None:
        """A robot's pose: frame id and position in metres."""
        if self.tracker is None:
            return
        name = self.fleet.robots[agent].name
        if frame_id not in ('', self.frame):
            log_limited(self, 'pose_frame', f'{name}: pose in frame {frame_id!r}, '
                        f'expected {self.frame!r} (transform it, or give AMCL poses); '
                        'ignored', level='warning')
            return
        try:
            cell = cv.point_to_cell(x, y, self.info)
        except cv.ConversionError as exc:
            log_limited(self, 'bad_pose', f'{name}: {exc}; ignored', level='warning')
            return
        if not self.tracker.inside(cell):
            log_limited(self, 'pose_outside', f'{name}: pose ({x:.2f}, {y:.2f}) lies outside '
                        'the map; ignored', level='warning')
            return
        events = self.tracker.on_pose(agent, cell, time.monotonic())
        if PoseEvent.BACK in events:
            self.get_logger().info(f'{name} reports again: back in the team')
        if PoseEvent.REACHED in events:
            self.reached_at[agent] = time.perf_counter()
            self.refused[agent] = False
        for event in (PoseEvent.COLLECTED, PoseEvent.COLLECTED_IN_DC):
            if event in events:
                self.counters[event.value] += 1
                self.publish_state_if_needed(force=True)  # the others see the task gone
                return
        self.publish_state_if_needed()

    def on_goal(self, agent: int, msg: PoseStamped) -> None:
        if self.tracker is None or self.info is None:
            return
        try:
            cell = cv.goal_to_cell(msg, self.info, self.frame)
        except cv.ConversionError as exc:
            log_limited(self, 'goal_malformed', f'{agent_ns(agent)}: {exc}; ignored')
            return
        now = time.monotonic()
        verdict = self.tracker.on_goal(agent, cv.stamp_to_ns(msg.header.stamp), cell, now)
        self.counters[f'goal_{verdict.value}'] += 1
        if verdict is not GoalVerdict.FORWARD:
            if verdict in (GoalVerdict.HOLD, GoalVerdict.BLOCKED, GoalVerdict.WALL):
                self.refused[agent] = True     # the robot waits tracker.retry s by rule
            self.publish_state_if_needed()     # the state in flight may be answered now
            return
        robot = self.tracker.robots[agent]
        goal = cv.goal_to_msg(cell, self.info, self.get_clock().now().to_msg(), self.frame)
        here = cv.cell_to_point(*robot.cell, self.info) if robot.cell is not None \
            else (goal.pose.position.x, goal.pose.position.y)
        z, w = yaw_quaternion(goal.pose.position.x - here[0], goal.pose.position.y - here[1])
        goal.pose.orientation.z, goal.pose.orientation.w = z, w
        self.pub_goal[agent].publish(goal)
        if self.reached_at[agent] is not None:
            latency = (time.perf_counter() - self.reached_at[agent]) * 1e3
            self.latency_ms.append(latency)
            if not self.refused[agent]:
                self.first_latency_ms.append(latency)
            self.reached_at[agent] = None
        self.publish_state_if_needed()         # robots that reached meanwhile: the next state

    def on_dc(self, agent: int, msg: OccupancyGrid) -> None:
        if self.tracker is None:
            return
        dc = accept_dc(self, agent, msg, self.info, self.frame)
        if dc is not None:
            self.tracker.set_dc(agent, dc)

    def on_tasks(self, msg: PoseArray) -> None:
        if self.tracker is None:
            self.pending_tasks = msg                # applied once the map is there
            return
        if msg.header.frame_id not in ('', self.frame):
            log_limited(self, 'tasks_frame', f'tasks in frame {msg.header.frame_id!r}, '
                        f'expected {self.frame!r}; ignored')
            return
        cells = []
        for pose in msg.poses:
            try:
                cells.append(cv.point_to_cell(pose.position.x, pose.position.y, self.info))
            except cv.ConversionError:
                cells.append((-1, -1))
        refused = self.tracker.set_tasks(cells)
        if refused:
            log_limited(self, 'task_refused', f'{len(refused)} of {len(cells)} task(s) lie '
                        f'off the map or on a wall cell (e.g. cell {refused[0]}); left out',
                        level='warning')
        self.get_logger().info(f'{int(self.tracker.objects.sum())} open task(s)')
        self.publish_state_if_needed(force=True)

    # -- states out ----------------------------------------------------------------------------
    def on_tick(self) -> None:
        if self.tracker is None:
            return
        for agent, event in self.tracker.tick(time.monotonic(), self.fleet.pose_timeout,
                                              self.fleet.goal_timeout):
            name = self.fleet.robots[agent].name
            self.counters[event] += 1
            if event == 'stale':
                self.get_logger().warning(
                    f'{name}: no pose for {self.fleet.pose_timeout:g} s: skipped until it '
                    'reports again (the others go on)')
            else:
                log_limited(self, 'goal_timeout', f'{name}: goal not reached within '
                            f'{self.fleet.goal_timeout:g} s; asking for a new one',
                            level='warning')
        self.publish_state_if_needed()

    def publish_state_if_needed(self, force: bool = False) -> None:
        now = time.monotonic()
        if not self.tracker.ready:
            return
        resend = self.p['resend_period']
        asked = self.tracker.due(now, resend) if force else self.tracker.to_ask(now, resend)
        if not (force or asked):
            return
        stamp_ns = max(self.get_clock().now().nanoseconds, self.last_stamp + 1)
        self.last_stamp = stamp_ns
        stamp = cv.ns_to_stamp(stamp_ns)
        # first the agents asked to decide: the others' policies skip this state, so a state
        # costs the policies (and this bridge, in answers) the robots it asks only
        self.pub_asking.publish(cv.decision_request_msg(stamp_ns, asked,
                                                        self.tracker.reserved()))
        self.pub_objects.publish(cv.objects_to_msg(self.tracker.objects, self.info, stamp,
                                                   self.frame))
        # the PoseArray's bytes written at once (ros/cdr.py), not a Python Pose per robot
        self.pub_poses.publish(pose_array_to_cdr(
            stamp.sec, stamp.nanosec, self.frame,
            cv.positions_to_points(self.tracker.positions(), self.info)))
        self.tracker.on_state(stamp_ns, now, asked)
        self.counters['states'] += 1

    def publish_status(self) -> None:
        if self.tracker is None:
            return
        msg = FleetStatus()
        msg.stamp = self.get_clock().now().to_msg()
        now = time.monotonic()
        for robot, state in zip(self.fleet.robots, self.tracker.robots):
            known = state.cell is not None
            msg.robots.append(RobotStatus(
                name=robot.name, agent=robot.agent,
                state='no_pose' if not known else 'stale' if state.stale else
                'driving' if state.goal is not None else 'waiting',
                cell_x=state.cell[0] if known else -1, cell_y=state.cell[1] if known else -1,
                pose_age_s=round(now - state.pose_time, 3) if known else -1.0,
                tasks_done=state.collected, tasks_done_in_dc=state.collected_in_dc,
                goals=state.goals, goal_timeouts=state.timeouts))
        msg.open_tasks = int(self.tracker.objects.sum())
        latency = np.asarray(self.latency_ms, dtype=np.float64)
        msg.goal_latency_count = int(latency.size)
        if latency.size:
            p50, p95 = np.percentile(latency, [50, 95])
            msg.goal_latency_p50_ms, msg.goal_latency_p95_ms = float(p50), float(p95)
        first = np.asarray(self.first_latency_ms, dtype=np.float64)
        msg.goal_latency_first_count = int(first.size)
        if first.size:
            p50, p95 = np.percentile(first, [50, 95])
            msg.goal_latency_first_p50_ms, msg.goal_latency_first_p95_ms = float(p50), float(p95)
        names = sorted(self.counters)
        msg.counter_names = names
        msg.counter_values = [int(self.counters[k]) for k in names]
        self.pub_status.publish(msg)


def main(args=None):
    def build(nodes: list) -> dict:
        bridge = FleetBridge()
        nodes += [bridge, bridge.dc_readers]
        return {'hot_nodes': [bridge]}
    spin_nodes(build, 'fleet_bridge', args)


if __name__ == '__main__':
    main()
