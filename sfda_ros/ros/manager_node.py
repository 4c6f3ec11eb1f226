"""`manager`: DC assignments of a scenario, published latched with every agent's ADC.

- Waits for the latched /map (size, resolution, origin), loads the scenario
  (config/scenarios/<scenario>.yaml, core dc.load_scenario) and publishes /agent_i/dc (canonical:
  100 in the DC) and /agent_i/adc (ADC_i = sum over j != i of DC_j, a count per cell), latched.
- Subscribes to every /agent_i/dc: a DC published by anyone else (the `dc` command, a
  `ros2 topic pub`, a fleet manager) becomes agent i's assignment; the manager re-latches it in
  canonical form and republishes every ADC at once (well within one step).
- Parameters `scenario` and `case` may change at runtime (`ros2 param set /manager scenario
  pattern1`); a scenario that does not load is refused with its error and the last good
  assignment stays. A `random` scenario (random_dcs) draws a new assignment after every episode
  reported on /sim/episode; `cycle_cases` walks through the cases one episode at a time.
- A case with a `schedule` re-assigns DCs during every episode: the change for state k is
  published when /clock shows state k - 1 (steps counted from the episode's first stamp, which
  /sim/episode gives as next_episode_stamp_ns; `step_period` must equal the sim's), so the sim,
  holding state k until the ADCs match, sends state k with it. Each episode starts again with
  the case's first assignment (give the sim episode_dcs:=true).
- A /agent_k/dc topic for an agent outside the team (k >= n_agents) is reported (log + counter).
"""

from __future__ import annotations

import collections
import os
import tempfile
import time

from nav_msgs.msg import OccupancyGrid
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from sfda_ros.core.dc import aggregate_adc, DCError, load_scenario
from sfda_ros.core.protocol import agent_ns, Backlog
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos
from sfda_ros.ros.intake import accept_dc, report_unknown_agents, take_up_backlog
from sfda_ros.ros.logs import log_limited
from sfda_ros.ros.parameters import check, coerce, declare, ParameterError
from sfda_ros.ros.process import spin_single_node

PARAMETERS = {
    'scenario': ('exp2', 'scenario in config/scenarios/ (paper_biased, pattern1, pattern2, exp2, '
                 'random) or a scenario YAML path'),
    'case': ('0', 'case of the scenario: index or name (paper_biased has 16)'),
    'n_agents': (4, 'N, number of agents'),
    'seed': (0, 'seed of the per-episode draws of a random scenario'),
    'cycle_cases': (False, 'advance to the next case after every episode'),
    'step_period': (0.1, "sim seconds per step, the sim's step_period (for scheduled DCs)"),
    'state_file': ('', 'where the current assignment is saved on every change; default '
                       '$ROS_HOME/sfda_ros/manager_state_d<domain>_<node>.npz (ROS_HOME: '
                       '~/.ros; one file per domain id and node name)'),
    'restore_within': (120.0, 'on start, take the saved assignment instead of the scenario when '
                              'it was saved at most this many seconds ago for the same map and '
                              'team (a restart); 0: always start from the scenario'),
}


class ManagerNode(Node):
    """Publishes and adopts DC assignments; keeps every ADC consistent with them."""

    def __init__(self, **kwargs):
        super().__init__('manager', **kwargs)
        p = declare(self, PARAMETERS, live=('scenario', 'case'))
        check(p['n_agents'] >= 1, 'n_agents', p['n_agents'], '>= 1')
        check(p['step_period'] > 0, 'step_period', p['step_period'], '> 0')
        check(p['seed'] >= 0, 'seed', p['seed'], '>= 0')
        self.n = p['n_agents']
        self.p = p
        self.rng = np.random.default_rng(p['seed'])
        self.counters = collections.Counter()
        self.info = None
        self.shape = None
        self.dcs = None               # (N, X, Y) bool, the current assignment
        self.dc_names = ['?'] * self.n
        self.scenario = None
        self.case_index = 0
        self.pending_echo = [collections.deque(maxlen=16) for _ in range(self.n)]
        self.period_ns = cv.step_to_ns(1, p['step_period'])
        self.episode_start_ns = 0     # stamp of the current episode's state 0 (a fresh sim: 0)
        self.start_from_sim = False   # episode_start_ns came from a /sim/episode summary
        self.schedule_next = 0        # index of the next scheduled change of this episode
        self.clock_sub = None         # /clock, only while the case has a schedule
        self.own_gids = [set() for _ in range(self.n)]
        self.reported_unknown = set()
        self.backlog = Backlog()      # on_dc calls of DCs that arrived before /map
        self.state_file = p['state_file'] or default_state_file(
            self.context.get_domain_id(), self.get_fully_qualified_name())

        self.pub_dc = [self.create_publisher(OccupancyGrid, f'{agent_ns(i)}/dc', qos.LATCHED)
                       for i in range(self.n)]
        self.pub_adc = [self.create_publisher(OccupancyGrid, f'{agent_ns(i)}/adc', qos.LATCHED)
                        for i in range(self.n)]
        self.create_subscription(OccupancyGrid, 'map', self.on_map, qos.LATCHED)
        for i in range(self.n):
            qos.subscribe_any_durability(self, OccupancyGrid, f'{agent_ns(i)}/dc',
                                         lambda msg, gid, i=i: self.on_dc(i, msg, gid))
        self.create_subscription(String, 'sim/episode', self.on_episode, qos.EPISODE)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.create_timer(1.0, self.scan_unknown_agents)
        self.get_logger().info(f"scenario {p['scenario']!r} case {p['case']!r} for {self.n} "
                               'agents; waiting for /map')

    # -- scenario --------------------------------------------------------------------------

    def load(self, scenario: str, case: str):
        """(Scenario, case index) or raise DCError with the reason."""
        loaded = load_scenario(scenario, self.shape, self.n)
        if not loaded.cases:
            return loaded, 0
        names = [c.name for c in loaded.cases]
        case = str(case)
        if case in names:
            return loaded, names.index(case)
        try:
            index = int(case)
        except ValueError:
            raise DCError(f'scenario {loaded.name!r} has no case {case!r}; cases: {names}')
        if not 0 <= index < len(names):
            raise DCError(f'scenario {loaded.name!r} has cases 0..{len(names) - 1}, not {index}')
        return loaded, index

    def current_case(self):
        sc = self.scenario
        return sc.cases[self.case_index % len(sc.cases)] if sc and sc.cases else None

    def apply_case(self) -> None:
        """Assign the current case (or a random draw) and publish every DC and ADC."""
        sc = self.scenario
        case = self.current_case() or sc.draw(self.rng, self.shape, self.n)
        self.schedule_next = 0
        self.assign(case.dcs, case.dc_names, f'scenario {sc.name!r} case {case.name!r}')
        if case.schedule and self.clock_sub is None:
            self.clock_sub = self.create_subscription(Clock, 'clock', self.on_clock, qos.CLOCK)
        elif not case.schedule and self.clock_sub is not None:
            self.destroy_subscription(self.clock_sub)
            self.clock_sub = None

    def assign(self, dcs, dc_names, what: str) -> None:
        self.dcs = np.array(dcs, dtype=bool)
        self.dc_names = list(dc_names)
        # Saved before it is published: a Ctrl-C raises KeyboardInterrupt wherever the callback
        # is, and once anyone has seen an assignment a restart must take it up.
        self.save_state()
        for i in range(self.n):
            self.publish_dc(i)
        self.publish_adcs()
        self.get_logger().info(f'{what}: '
                               f'{dict(zip(map(agent_ns, range(self.n)), self.dc_names))}')

    def on_clock(self, msg: Clock) -> None:
        """Scheduled DCs: publish the change for state k once state k - 1 is on /clock."""
        case = self.current_case()
        if case is None or self.schedule_next >= len(case.schedule):
            return
        step = (cv.stamp_to_ns(msg.clock) - self.episode_start_ns) // self.period_ns
        while self.schedule_next < len(case.schedule) and \
                case.schedule[self.schedule_next].step <= step + 1:
            change = case.schedule[self.schedule_next]
            self.schedule_next += 1
            self.counters['scheduled_dcs'] += 1
            self.assign(change.dcs, change.dc_names,
                        f'case {case.name!r} from step {change.step}')

    def use_scenario(self, scenario: str, case: str) -> str | None:
        """Load and apply; on failure log, count and keep the last good assignment."""
        try:
            self.scenario, self.case_index = self.load(scenario, case)
        except (DCError, OSError, ValueError) as exc:
            self.counters['bad_scenario'] += 1
            keep = 'keeping the last good assignment' if self.dcs is not None else \
                'every agent gets the entire map meanwhile'
            self.get_logger().error(f'scenario {scenario!r} rejected (bad_scenario '
                                    f'#{self.counters["bad_scenario"]}): {exc}; {keep}')
            if self.dcs is None:
                self.dcs = np.ones((self.n,) + self.shape, dtype=bool)
                self.dc_names = ['entire'] * self.n
                for i in range(self.n):
                    self.publish_dc(i)
                self.publish_adcs()
            return str(exc)
        self.apply_case()
        return None

    def on_set_parameters(self, params) -> SetParametersResult:
        scenario, case = self.p['scenario'], self.p['case']
        for param in params:
            try:
                value = coerce(param.name, param.value, '')
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            if param.name == 'scenario':
                scenario = value
            elif param.name == 'case':
                case = value
            # every other parameter is declared read-only: rclpy refuses it before this
        if (scenario, case) == (self.p['scenario'], self.p['case']):
            return SetParametersResult(successful=True)
        if self.shape is None:
            return SetParametersResult(successful=False, reason='no /map received yet')
        if scenario != self.p['scenario'] and case == self.p['case']:
            case = '0'  # a new scenario starts at its first case unless told otherwise
        error = self.use_scenario(scenario, case)
        if error:
            return SetParametersResult(successful=False, reason=error)
        self.p['scenario'], self.p['case'] = scenario, case
        return SetParametersResult(successful=True)

    # -- publishing ------------------------------------------------------------------------

    def publish_dc(self, i: int) -> None:
        msg = cv.dc_to_msg(self.dcs[i], self.info)
        self.pending_echo[i].append(bytes(msg.data))
        self.pub_dc[i].publish(msg)

    def publish_adcs(self) -> None:
        adcs = aggregate_adc(self.dcs)
        for i in range(self.n):
            self.pub_adc[i].publish(cv.adc_to_msg(adcs[i], self.info))

    # -- callbacks -------------------------------------------------------------------------

    def on_map(self, msg: OccupancyGrid) -> None:
        if self.info is not None:
            if (msg.info.width, msg.info.height) != (self.info.width, self.info.height):
                self.get_logger().error('a /map of another size arrived; restart the manager '
                                        'to switch maps (keeping the current one)')
            return
        self.info = msg.info
        self.frame = msg.header.frame_id or cv.MAP_FRAME
        self.shape = cv.info_shape(msg.info)
        if not self.restore_state():
            self.use_scenario(self.p['scenario'], self.p['case'])
        # DCs latched by others before /map came (e.g. still on the graph when this manager
        # restarted), in arrival order: each checked as a later one is, the last good one wins.
        take_up_backlog(self, self.backlog, 'DC')

    # -- what survives a restart -------------------------------------------------------------

    def save_state(self) -> None:
        """Write the assignment (atomically) so a restarted manager can take it up again."""
        if self.dcs is None or self.p['restore_within'] <= 0:
            return
        try:
            folder = os.path.dirname(os.path.abspath(self.state_file))
            os.makedirs(folder, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=folder, suffix='.npz', delete=False) as tmp:
                np.savez(tmp, dcs=self.dcs, dc_names=np.array(self.dc_names),
                         saved_at=time.time(), scenario=self.p['scenario'],
                         case=self.p['case'])
            os.replace(tmp.name, self.state_file)
        except OSError as exc:
            log_limited(self, 'state_not_saved', f'cannot save the assignment to '
                        f'{self.state_file!r}: {exc}', level='warning')

    def restore_state(self) -> bool:
        """Take up a recently saved assignment for this map and team; True if done."""
        window = self.p['restore_within']
        if window <= 0 or not os.path.exists(self.state_file):
            return False
        try:
            with np.load(self.state_file) as data:
                dcs, names = data['dcs'].astype(bool), [str(n) for n in data['dc_names']]
                age = time.time() - float(data['saved_at'])
                scenario, case = str(data['scenario']), str(data['case'])
        except (OSError, ValueError, KeyError) as exc:
            self.get_logger().warning(f'ignored the saved assignment {self.state_file!r}: '
                                      f'{exc}')
            return False
        if dcs.shape != (self.n,) + self.shape or not 0 <= age <= window or \
                (scenario, case) != (self.p['scenario'], self.p['case']):
            return False               # another map, team or scenario: the scenario wins
        try:
            self.scenario, self.case_index = self.load(scenario, case)
        except (DCError, OSError, ValueError):
            return False               # use_scenario reports the broken scenario
        self.assign(dcs, names, f'restored the assignment saved {age:.0f} s ago '
                                f'({self.state_file})')
        return True

    def is_own(self, i: int, gid: bytes | None, data: bytes) -> bool:
        """True for this node's own publication coming back (by publisher GID; by content
        when the middleware gives no GID)."""
        echoes = self.pending_echo[i]
        if gid is not None and not self.own_gids[i]:
            self.own_gids[i] = qos.own_publisher_gids(self, f'{agent_ns(i)}/dc')
        own = gid in self.own_gids[i] if gid is not None else data in echoes
        if own and data in echoes:
            while echoes.popleft() != data:     # drop it and any older echo
                pass
        return own

    def on_dc(self, i: int, msg: OccupancyGrid, gid: bytes | None = None) -> None:
        if self.info is None:
            self.backlog.add(self.on_dc, i, msg, gid)     # taken up once /map has arrived
            return
        if self.is_own(i, gid, bytes(msg.data)):
            return
        dc = accept_dc(self, i, msg, self.info, self.frame)
        if dc is None:
            return
        if self.dcs is not None and np.array_equal(dc, self.dcs[i]):
            return
        self.counters['external_dc'] += 1
        self.dcs[i] = dc
        self.dc_names[i] = 'external'
        self.save_state()                 # before publishing (assign says why)
        self.publish_dc(i)
        self.publish_adcs()
        log_limited(self, 'external_dc_lines', f'{agent_ns(i)} re-directed by an external DC '
                    f'({int(dc.sum())} cells); every ADC updated', level='info')

    def on_episode(self, msg: String) -> None:
        if self.scenario is None:
            return
        try:
            summary = cv.msg_to_episode(msg)
        except cv.ConversionError as exc:
            self.get_logger().error(f'ignored a /sim/episode message: {exc}')
            return
        start = summary.get('next_episode_stamp_ns')
        if isinstance(start, int):
            steps = summary.get('steps')
            if self.start_from_sim and isinstance(steps, int) and steps > 0 and \
                    start - self.episode_start_ns != steps * self.period_ns and \
                    'step_period' not in self.counters:
                self.counters['step_period'] += 1
                self.get_logger().error(
                    f"parameter step_period {self.p['step_period']} s does not match the sim's "
                    f'({(start - self.episode_start_ns) / steps * 1e-9:g} s per step): '
                    'scheduled DCs come at the wrong steps')
            self.episode_start_ns, self.start_from_sim = start, True
        if not self.scenario.cases:
            self.apply_case()             # random scenario: a new draw per episode
        elif self.p['cycle_cases']:
            self.case_index = (self.case_index + 1) % len(self.scenario.cases)
            self.apply_case()
        elif self.current_case().schedule:
            self.apply_case()             # back to the case's first assignment

    def scan_unknown_agents(self) -> None:
        report_unknown_agents(self, '/dc', self.n, self.reported_unknown)


def default_state_file(domain_id: int, fully_qualified_name: str) -> str:
    """$ROS_HOME/sfda_ros/manager_state_d<domain>_<node>.npz: one file per system, so two
    systems on one host (other ROS_DOMAIN_IDs, or managers in other namespaces) never read or
    overwrite each other's assignment."""
    home = os.environ.get('ROS_HOME') or os.path.join(os.path.expanduser('~'), '.ros')
    node = fully_qualified_name.strip('/').replace('/', '__') or 'manager'
    return os.path.join(home, 'sfda_ros', f'manager_state_d{int(domain_id)}_{node}.npz')


def main(args=None):
    spin_single_node(ManagerNode, 'manager', args)


if __name__ == '__main__':
    main()
