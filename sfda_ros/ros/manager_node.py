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
The rules are core.manager_protocol's (rclpy-free, tested with a fake clock); this node is
their message side.
"""

from __future__ import annotations

import os

from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from sfda_ros.core.manager_protocol import (AssignmentStore, EchoFilter, ManagerProtocol,
                                            ManagerSettings, PublishADC, PublishDC, WatchClock)
from sfda_ros.core.protocol import agent_ns, Backlog, Log
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos
from sfda_ros.ros.intake import (accept_dc, report_unknown_agents, subscribe_any_durability,
                                 take_up_backlog)
from sfda_ros.ros.logs import log_line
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
        state_file = p['state_file'] or default_state_file(
            self.context.get_domain_id(), self.get_fully_qualified_name())
        self.protocol = ManagerProtocol(
            ManagerSettings(n_agents=self.n, seed=p['seed'], cycle_cases=p['cycle_cases'],
                            step_period=p['step_period']),
            p['scenario'], p['case'], AssignmentStore(state_file, p['restore_within']))
        self.counters = self.protocol.counters   # one count of everything this node reports
        self.info = None
        self.frame = cv.MAP_FRAME
        self.clock_sub = None         # /clock, only while the case has a schedule
        self.echoes = EchoFilter(self.n)
        self.reported_unknown = set()
        self.backlog = Backlog()      # on_dc calls of DCs that arrived before /map

        self.pub_dc = [self.create_publisher(OccupancyGrid, f'{agent_ns(i)}/dc', qos.LATCHED)
                       for i in range(self.n)]
        self.pub_adc = [self.create_publisher(OccupancyGrid, f'{agent_ns(i)}/adc', qos.LATCHED)
                        for i in range(self.n)]
        self.create_subscription(OccupancyGrid, 'map', self.on_map, qos.LATCHED)
        for i in range(self.n):
            subscribe_any_durability(self, OccupancyGrid, f'{agent_ns(i)}/dc',
                                     lambda msg, i=i: self.on_dc(i, msg))
        self.create_subscription(String, 'sim/episode', self.on_episode, qos.EPISODE)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.create_timer(1.0, self.scan_unknown_agents)
        self.get_logger().info(f"scenario {p['scenario']!r} case {p['case']!r} for {self.n} "
                               'agents; waiting for /map')

    @property
    def dcs(self):
        """(N, X, Y) bool, the current assignment (None before /map)."""
        return self.protocol.dcs

    @property
    def dc_names(self) -> list[str]:
        return self.protocol.dc_names

    # -- outputs ---------------------------------------------------------------------------

    def emit(self, outputs: list) -> None:
        for item in outputs:
            if isinstance(item, PublishDC):
                self.publish_dc(item)
            elif isinstance(item, PublishADC):
                self.pub_adc[item.agent].publish(cv.adc_to_msg(item.adc, self.info))
            elif isinstance(item, WatchClock):
                self.watch_clock(item.enabled)
            elif isinstance(item, Log):
                log_line(self, item)

    def publish_dc(self, item: PublishDC) -> None:
        msg = cv.dc_to_msg(item.dc, self.info, self.get_clock().now().to_msg())
        self.echoes.sent(item.agent, cv.stamp_to_ns(msg.header.stamp), bytes(msg.data))
        self.pub_dc[item.agent].publish(msg)

    def watch_clock(self, enabled: bool) -> None:
        if enabled and self.clock_sub is None:
            self.clock_sub = self.create_subscription(Clock, 'clock', self.on_clock, qos.CLOCK)
        elif not enabled and self.clock_sub is not None:
            self.destroy_subscription(self.clock_sub)
            self.clock_sub = None

    # -- callbacks -------------------------------------------------------------------------

    def on_map(self, msg: OccupancyGrid) -> None:
        first = self.info is None
        if first:
            self.info = msg.info
            self.frame = msg.header.frame_id or cv.MAP_FRAME
        self.emit(self.protocol.on_map(cv.info_shape(msg.info)))
        if first:
            # DCs latched by others before /map came (e.g. still on the graph when this
            # manager restarted), in arrival order: each checked as a later one is, the last
            # good one wins.
            take_up_backlog(self, self.backlog, 'DC')

    def on_dc(self, i: int, msg: OccupancyGrid) -> None:
        if self.info is None:
            self.backlog.add(self.on_dc, i, msg)     # taken up once /map has arrived
            return
        if self.echoes.is_own(i, cv.stamp_to_ns(msg.header.stamp), bytes(msg.data)):
            return                                   # this node's own DC coming back
        dc = accept_dc(self, i, msg, self.info, self.frame)
        if dc is not None:
            self.emit(self.protocol.on_external_dc(i, dc))

    def on_clock(self, msg: Clock) -> None:
        self.emit(self.protocol.on_clock(cv.stamp_to_ns(msg.clock)))

    def on_episode(self, msg: String) -> None:
        try:
            summary = cv.msg_to_episode(msg)
        except cv.ConversionError as exc:
            self.get_logger().error(f'ignored a /sim/episode message: {exc}')
            return
        self.emit(self.protocol.on_episode(summary))

    def on_set_parameters(self, params) -> SetParametersResult:
        scenario, case = self.protocol.scenario_name, self.protocol.case_name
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
        error, outputs = self.protocol.set_scenario(scenario, case)
        self.emit(outputs)
        return SetParametersResult(successful=error is None, reason=error or '')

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
