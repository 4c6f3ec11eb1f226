"""The fleet file (config/fleet.yaml): which robot is which agent, and where its topics are.

    map_frame: map               # frame of the poses the bridge accepts and of the goals it sends
    tasks_topic: /tasks          # geometry_msgs/PoseArray of task locations (map frame)
    goal_timeout: 30.0           # s: a goal not reached by then is given up (a new one is sent)
    pose_timeout: 5.0            # s: a robot without a pose for this long is marked stale
    robots:
      - name: robot_a            # any ROS name; the agent id is its index unless `agent` is set
        namespace: /robot_a      # default /<name>; topics below are relative to it
        pose_topic: odom         # nav_msgs/Odometry, or with pose_type: amcl
        pose_type: odometry      # odometry | amcl (geometry_msgs/PoseWithCovarianceStamped)
        goal_topic: goal_pose    # geometry_msgs/PoseStamped, what nav2's bt_navigator takes

ROS-free: the bridge node (ros/fleet_bridge_node.py) and the `dc` CLI (robot names) read it.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math
import re

import numpy as np

from sfda_ros.core.data_files import load_data_yaml

POSE_TYPES = ('odometry', 'amcl')
_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*')


class FleetError(ValueError):
    """A fleet file is malformed, or a robot name is not in it."""


@dataclass(frozen=True)
class Robot:
    """One robot: its agent id and its fully qualified topics."""

    name: str
    agent: int
    pose_topic: str
    pose_type: str
    goal_topic: str


@dataclass(frozen=True)
class Fleet:
    """A validated fleet file; robots are ordered by agent id (0..N-1, each once)."""

    robots: tuple[Robot, ...]
    map_frame: str = 'map'
    tasks_topic: str = '/tasks'
    goal_timeout: float = 30.0
    pose_timeout: float = 5.0

    @property
    def n_agents(self) -> int:
        return len(self.robots)

    def agent_of(self, name: str) -> int:
        """The agent id of robot `name` (FleetError naming the known robots otherwise)."""
        for robot in self.robots:
            if robot.name == name.strip('/'):
                return robot.agent
        raise FleetError(f'robot {name!r} is not in the fleet file; its robots are '
                         f'{[r.name for r in self.robots]}')


def _topic(namespace: str, topic: str) -> str:
    return topic if topic.startswith('/') else f"{namespace.rstrip('/')}/{topic}"


def parse_fleet(data, where: str = 'fleet file') -> Fleet:
    """A Fleet from the YAML mapping above; FleetError names the first problem."""
    if not isinstance(data, dict) or not isinstance(data.get('robots'), list) or \
            not data['robots']:
        raise FleetError(f"{where}: expected a mapping with a non-empty list 'robots'")
    known = {'map_frame', 'tasks_topic', 'goal_timeout', 'pose_timeout', 'robots'}
    unknown = sorted(set(data) - known)
    if unknown:
        raise FleetError(f'{where}: unknown key(s) {unknown}; expected {sorted(known)}')
    timeouts = {}
    for key, default in (('goal_timeout', 30.0), ('pose_timeout', 5.0)):
        value = data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value) or value <= 0:
            raise FleetError(f'{where}: {key} = {value!r}; expected seconds > 0')
        timeouts[key] = float(value)
    robots = []
    for k, entry in enumerate(data['robots']):
        if not isinstance(entry, dict) or not isinstance(entry.get('name'), str):
            raise FleetError(f"{where}: robots[{k}] must be a mapping with a 'name'")
        name = entry['name'].strip('/')
        if not _NAME.fullmatch(name):
            raise FleetError(f'{where}: robot name {entry["name"]!r} is not a valid ROS name')
        extra = sorted(set(entry) - {'name', 'agent', 'namespace', 'pose_topic', 'pose_type',
                                     'goal_topic'})
        if extra:
            raise FleetError(f'{where}: robot {name!r}: unknown key(s) {extra}')
        agent = entry.get('agent', k)
        if isinstance(agent, bool) or not isinstance(agent, int) or agent < 0:
            raise FleetError(f'{where}: robot {name!r}: agent = {agent!r}; expected an id >= 0')
        pose_type = entry.get('pose_type', 'odometry')
        if pose_type not in POSE_TYPES:
            raise FleetError(f'{where}: robot {name!r}: pose_type {pose_type!r}; expected one '
                             f'of {list(POSE_TYPES)}')
        namespace = str(entry.get('namespace', f'/{name}'))
        if not namespace.startswith('/'):
            namespace = '/' + namespace
        default_pose = 'odom' if pose_type == 'odometry' else 'amcl_pose'
        robots.append(Robot(name, agent,
                            _topic(namespace, str(entry.get('pose_topic', default_pose))),
                            pose_type, _topic(namespace, str(entry.get('goal_topic',
                                                                       'goal_pose')))))
    names = [r.name for r in robots]
    if len(set(names)) != len(names):
        raise FleetError(f'{where}: robot names repeat: {names}')
    agents = sorted(r.agent for r in robots)
    if agents != list(range(len(robots))):
        raise FleetError(f'{where}: agent ids {agents}: expected each of 0..{len(robots) - 1} '
                         'once (the policies are agent_0..agent_{N-1})')
    return Fleet(robots=tuple(sorted(robots, key=lambda r: r.agent)),
                 map_frame=str(data.get('map_frame', 'map')),
                 tasks_topic=str(data.get('tasks_topic', '/tasks')), **timeouts)


def load_fleet(path: str) -> Fleet:
    """Read and validate a fleet YAML file (FleetError on any problem)."""
    path, data = load_data_yaml(path, '.', FleetError, 'fleet')
    return parse_fleet(data, f'fleet file {path!r}')


# ------------------------------------------------------------------ the bridge's bookkeeping

@dataclass
class RobotState:
    """What the bridge knows of one robot (times are the caller's clock, in seconds)."""

    cell: tuple[int, int] | None = None     # game cell of its last pose
    pose_time: float = -math.inf            # when that pose arrived
    goal: tuple[int, int] | None = None     # the cell it is driving to
    goal_time: float = 0.0                  # when that goal was sent
    awaiting_since: float | None = None     # wants a decision since then (None: it has a goal)
    covered_by: int | None = None           # stamp of the first state that asked it while awaiting
    asked_at: float = -math.inf             # when a state last asked it
    hold_until: float = -math.inf           # after a hold / blocked answer: ask again then
    blocked_on: tuple[int, int] | None = None   # the cell a blocked answer wanted
    stale: bool = False
    collected: int = 0
    collected_in_dc: int = 0
    goals: int = 0
    timeouts: int = 0


class PoseEvent(str, enum.Enum):
    """What a robot's pose told the tracker (FleetTracker.on_pose); the value names the
    bridge's counter."""

    BACK = 'back'                          # it was stale and reports again
    COLLECTED = 'collected'                # a task at its cell, outside its DC
    COLLECTED_IN_DC = 'collected_in_dc'    # a task at its cell, inside its DC
    REACHED = 'reached'                    # it is on its goal cell


class GoalVerdict(str, enum.Enum):
    """What to do with a policy's goal (FleetTracker.on_goal); the value names the bridge's
    counter (goal_<value>)."""

    FORWARD = 'forward'            # send it to the robot
    HOLD = 'hold'                  # its own cell: the robot asks again after `retry`
    BLOCKED = 'blocked'            # another robot's cell or goal: asks again after `retry`,
    #                                or sooner when a robot arrives in or leaves that cell
    WALL = 'wall'                  # a wall: asks again after `retry`
    STALE_ROBOT = 'stale_robot'    # ignored: the robot reports no pose
    NOT_WAITING = 'not_waiting'    # ignored: the robot has a goal
    OLD_STATE = 'old_state'        # ignored: the answer to an older state


class FleetTracker:
    """The fleet bridge's logic without ROS: robot cells, open tasks, goals and their timeouts.

    The node feeds it poses (as game cells), task cells, DCs, the stamps of the states it
    publishes and the goals the policies answer with; it says which goal to forward to which
    robot. A robot needs a decision when it has no goal, reached its goal (its pose is in the
    goal cell) or its goal timed out; a state asks it once (`due`, the decision request), again
    only after `resend` s without an answer, and the first answer to a state that asked it
    since it began waiting is forwarded. A robot whose pose is older than
    `pose_timeout` is stale: skipped (no decision, no wait) until it reports again; it keeps its
    last cell in the published state, where the others see it. A goal onto a wall, another
    robot's cell or goal, or a hold, is not forwarded (the game's rule: that move does not
    happen): the robot asks again after `retry` seconds - or, after a blocked answer, as soon
    as a robot's pose arrives in or leaves the cell it wanted (the robot it wanted to follow
    got there, or the one in it moved on), whichever comes first: the next state shows what
    changed, and the robot does not sit out the rest of the step.
    """

    def __init__(self, fleet: Fleet, walls, retry: float = 0.2):
        self.fleet = fleet
        self.n = fleet.n_agents
        self.shape = tuple(walls.shape)
        self.walls = walls
        self.retry = retry
        self.robots = [RobotState() for _ in range(self.n)]
        self.objects = np.zeros(self.shape, dtype=bool)
        self.dcs = np.ones((self.n,) + self.shape, dtype=bool)
        self.last_state: tuple[int, float] | None = None     # (stamp, time published)
        self.in_flight: set[int] = set()     # agents asked and not answered yet
        self.unreported = self.n             # robots with no pose yet (a cell is never lost)
        self.blocked_waiters: dict[tuple[int, int], set[int]] = {}   # cell -> agents blocked

    # -- inputs ------------------------------------------------------------------------------
    def inside(self, cell) -> bool:
        return 0 <= cell[0] < self.shape[0] and 0 <= cell[1] < self.shape[1]

    def on_pose(self, agent: int, cell: tuple[int, int], now: float) -> list[PoseEvent]:
        """A robot's pose, as a cell inside the grid. Returns its PoseEvents, in order."""
        robot, events = self.robots[agent], []
        if robot.stale:
            robot.stale = False
            events.append(PoseEvent.BACK)
        if robot.cell is None:
            self.unreported -= 1
        cell = (int(cell[0]), int(cell[1]))
        if cell != robot.cell and self.blocked_waiters:
            self._release_blocked(robot.cell, now)
            self._release_blocked(cell, now)
        robot.cell, robot.pose_time = cell, now
        if self.objects[robot.cell]:
            self.objects[robot.cell] = False
            robot.collected += 1
            in_dc = bool(self.dcs[agent][robot.cell])
            robot.collected_in_dc += in_dc
            events.append(PoseEvent.COLLECTED_IN_DC if in_dc else PoseEvent.COLLECTED)
        if robot.goal is not None and robot.cell == robot.goal:
            robot.goal = None
            events.append(PoseEvent.REACHED)
        if robot.goal is None and robot.awaiting_since is None:
            robot.awaiting_since, robot.covered_by = now, None
        return events

    def _release_blocked(self, cell, now: float) -> None:
        """The robots whose blocked answer wanted `cell`, still holding for it: ask them
        again from now (see the class docstring)."""
        for agent in self.blocked_waiters.pop(cell, ()):
            waiter = self.robots[agent]
            if waiter.blocked_on == cell:
                waiter.blocked_on = None
                waiter.hold_until = min(waiter.hold_until, now)

    def set_tasks(self, cells) -> list[tuple[int, int]]:
        """Replace the open tasks by these cells; returns the cells refused (outside the grid
        or on a wall: no robot can be seen there)."""
        self.objects[:] = False
        refused = []
        for cell in cells:
            cell = (int(cell[0]), int(cell[1]))
            if not self.inside(cell) or self.walls[cell]:
                refused.append(cell)
            else:
                self.objects[cell] = True
        return refused

    def set_dc(self, agent: int, dc) -> None:
        self.dcs[agent] = dc

    # -- time ------------------------------------------------------------------------------
    def tick(self, now: float, pose_timeout: float, goal_timeout: float) -> list[tuple]:
        """Stale robots and timed-out goals: [(agent, 'stale' | 'timeout')]."""
        events = []
        for agent, robot in enumerate(self.robots):
            if robot.cell is None:
                continue
            if not robot.stale and now - robot.pose_time > pose_timeout:
                robot.stale = True
                robot.goal, robot.awaiting_since = None, None
                events.append((agent, 'stale'))
                continue
            if robot.goal is not None and now - robot.goal_time > goal_timeout:
                robot.goal = None
                robot.timeouts += 1
                robot.awaiting_since, robot.covered_by = now, None
                events.append((agent, 'timeout'))
        return events

    @property
    def ready(self) -> bool:
        """Every robot reported a pose once (the state needs all N positions). Kept as a count:
        the bridge asks on every pose, and a scan of N robots each time cost a 64-robot
        fleet's bridge a tenth of its time (bench_fleet profile)."""
        return self.unreported == 0

    def waiting(self, now: float) -> list[int]:
        """Agents that want a decision now."""
        return [a for a, r in enumerate(self.robots) if not r.stale and
                r.awaiting_since is not None and now >= r.hold_until]

    def due(self, now: float, resend: float) -> list[int]:
        """Waiting agents the next state asks: those no state asked since they began waiting,
        and those asked `resend` s ago or more with no answer taken (a lost message, a
        restarted policy). A robot whose answer is on its way is not asked again: with 128
        robots the answers came later than a state's wait for them, and every state asked
        them all again (2026-12-22: 17,000 answers to old states in 20 s)."""
        return self._due(self.waiting(now), now, resend)

    def _due(self, waiting: list[int], now: float, resend: float) -> list[int]:
        return [a for a in waiting if self.robots[a].covered_by is None or
                now - self.robots[a].asked_at >= resend]

    def wants_state(self, now: float, resend: float, in_flight_wait: float = 0.1) -> bool:
        """Publish a state now? For a robot no state asked yet - once the robots asked before
        have their answers (or `in_flight_wait` s passed since the last state): every state
        costs each policy a forward pass, so robots that arrive meanwhile share the next one -
        or to ask again a robot `due` after `resend` s."""
        return bool(self.to_ask(now, resend, in_flight_wait))

    def to_ask(self, now: float, resend: float, in_flight_wait: float = 0.1) -> list[int]:
        """The agents a state published now asks (`due`), or [] when no state is wanted now
        (`wants_state`): one scan of the fleet for both questions."""
        if not self.ready:
            return []
        waiting = self.waiting(now)
        due = self._due(waiting, now, resend)
        if any(self.robots[a].covered_by is None for a in due):
            since = math.inf if self.last_state is None else now - self.last_state[1]
            self.in_flight &= set(waiting)
            return due if not self.in_flight or since >= in_flight_wait else []
        return due

    def reserved(self) -> np.ndarray:
        """(K, 2) int cells of the goals the robots are driving to: a state's decision request
        names them, so the policies do not answer with a goal `on_goal` refuses as blocked."""
        goals = [r.goal for r in self.robots if r.goal is not None]
        return np.array(goals, dtype=np.int64).reshape(-1, 2)

    def positions(self):
        """(N, 2) int cells of every robot (its last known cell)."""
        return np.array([r.cell for r in self.robots], dtype=np.int64)

    def on_state(self, stamp: int, now: float, asked) -> None:
        """A state stamped `stamp` was published at `now`, asking the agents `asked` (due)."""
        self.last_state = (stamp, now)
        self.in_flight |= set(asked)
        for agent in asked:
            robot = self.robots[agent]
            robot.asked_at = now
            if robot.covered_by is None:
                robot.covered_by = stamp

    def on_goal(self, agent: int, stamp: int, cell: tuple[int, int],
                now: float) -> GoalVerdict:
        """A policy's answer (a cell inside the grid); what to do with it (GoalVerdict)."""
        robot = self.robots[agent]
        if robot.stale:
            return GoalVerdict.STALE_ROBOT
        if robot.awaiting_since is None:
            return GoalVerdict.NOT_WAITING
        if robot.covered_by is None or stamp < robot.covered_by:
            return GoalVerdict.OLD_STATE
        self.in_flight.discard(agent)
        cell = (int(cell[0]), int(cell[1]))
        robot.blocked_on = None
        if self.walls[cell]:
            robot.hold_until, robot.covered_by = now + self.retry, None
            return GoalVerdict.WALL
        if cell == robot.cell:
            robot.hold_until, robot.covered_by = now + self.retry, None
            return GoalVerdict.HOLD
        taken = {r.cell for k, r in enumerate(self.robots) if k != agent} | \
            {r.goal for k, r in enumerate(self.robots) if k != agent and r.goal is not None}
        if cell in taken:
            robot.hold_until, robot.covered_by = now + self.retry, None
            robot.blocked_on = cell
            self.blocked_waiters.setdefault(cell, set()).add(agent)
            return GoalVerdict.BLOCKED
        robot.goal, robot.goal_time = cell, now
        robot.awaiting_since, robot.covered_by = None, None
        robot.goals += 1
        return GoalVerdict.FORWARD


def top_up_tasks(open_tasks: np.ndarray, walls: np.ndarray, count: int,
                 rng: np.random.Generator) -> np.ndarray:
    """A stand-in task source's next task set: the open tasks (X, Y) bool, plus new tasks on
    random free cells that hold none until `count` are open (fewer when the map runs out).

    Returns (K, 2) int [x, y] cells, the open ones first (as they were, in cell order).
    """
    open_cells = np.argwhere(open_tasks & ~walls)
    missing = count - len(open_cells)
    if missing <= 0:
        return open_cells
    candidates = np.argwhere(~walls & ~open_tasks)
    picks = rng.choice(len(candidates), size=min(missing, len(candidates)), replace=False)
    return np.concatenate([open_cells, candidates[np.sort(picks)]])
