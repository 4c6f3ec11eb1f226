"""`viz`: the team's state as visualization_msgs/MarkerArray on /sim/markers (RViz, Foxglove).

Reads what the sim (or `fleet_bridge`, with robots instead of the sim) publishes: /map,
/objects, /agents/poses, every /agent_i/dc and /agent_i/goal_pose. For every state (an
/agents/poses message and the /objects of the same stamp) it publishes one MarkerArray
(ros/markers.py): a cube per agent in its colour, its goal as an arrow, its DC as an outline in
the same colour, the objects, and the collections of the last `trail_steps` states.
A bad message is logged (rate-limited) and skipped; the last good one of each kind stays.
"""

from __future__ import annotations

import collections
import time

from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
import numpy as np
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from sfda_ros.core.protocol import agent_ns, Backlog
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos
from sfda_ros.ros.intake import (accept_dc, convert_or_log, subscribe_any_durability,
                                 take_up_backlog)
from sfda_ros.ros.logs import log_limited
from sfda_ros.ros.markers import StateMarkers
from sfda_ros.ros.parameters import check, declare
from sfda_ros.ros.process import spin_single_node

PARAMETERS = {
    'n_agents': (4, 'N, number of agents (their /agent_i/dc and /agent_i/goal_pose are read)'),
    'trail_steps': (10, 'collections stay visible for this many states, fading'),
    'max_rate_hz': (10.0, 'publish the markers of at most this many states per wall second '
                          '(the trail still takes every state); 0: every state'),
}


class VizNode(Node):
    """See the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('viz', **kwargs)
        p = declare(self, PARAMETERS)
        check(p['n_agents'] >= 1, 'n_agents', p['n_agents'], '>= 1')
        check(p['trail_steps'] >= 1, 'trail_steps', p['trail_steps'], '>= 1')
        check(p['max_rate_hz'] >= 0, 'max_rate_hz', p['max_rate_hz'], '>= 0')
        self.p = p
        self.n = p['n_agents']
        self.counters = collections.Counter()
        self.info = None
        self.frame = cv.MAP_FRAME
        self.dcs = [None] * self.n
        self.backlog = Backlog()        # DCs that came before /map
        self.goals = np.full((self.n, 2), -1, dtype=np.int64)
        self.objects = {}               # stamp ns -> (X, Y) bool, the last few states
        self.markers = StateMarkers(p['trail_steps'], p['max_rate_hz'])
        self.pub = self.create_publisher(MarkerArray, 'sim/markers', qos.STATE)
        self.create_subscription(OccupancyGrid, 'map', self.on_map, qos.LATCHED)
        self.create_subscription(OccupancyGrid, 'objects', self.on_objects, qos.STATE)
        self.create_subscription(PoseArray, 'agents/poses', self.on_poses, qos.STATE)
        for i in range(self.n):
            subscribe_any_durability(self, OccupancyGrid, f'{agent_ns(i)}/dc',
                                     lambda msg, i=i: self.on_dc(i, msg))
            self.create_subscription(PoseStamped, f'{agent_ns(i)}/goal_pose',
                                     lambda msg, i=i: self.on_goal(i, msg), qos.STATE)
        self.get_logger().info(f'markers of {self.n} agents on {self.pub.topic_name}; '
                               'waiting for /map')

    def on_map(self, msg: OccupancyGrid) -> None:
        if self.info is not None and cv.info_shape(msg.info) != cv.info_shape(self.info):
            self.dcs = [None] * self.n       # the old DCs do not fit the new grid
            self.objects.clear()
            self.markers.clear()
        first = self.info is None
        self.info = msg.info
        self.frame = msg.header.frame_id or cv.MAP_FRAME
        if first:
            # A latched DC reaches this reader once, and DDS does not order it after /map.
            take_up_backlog(self, self.backlog, 'DC')

    def on_dc(self, i: int, msg: OccupancyGrid) -> None:
        if self.info is None:
            self.backlog.add(self.on_dc, i, msg)     # checked once /map has come
            return
        dc = accept_dc(self, i, msg, self.info, self.frame)
        if dc is not None:
            self.dcs[i] = dc

    def on_goal(self, i: int, msg: PoseStamped) -> None:
        if self.info is None:
            return
        try:
            self.goals[i] = cv.goal_to_cell(msg, self.info, self.frame)
        except cv.ConversionError as exc:
            log_limited(self, 'bad_goal', f'ignored a goal of {agent_ns(i)}: {exc}',
                        level='warning')

    def on_objects(self, msg: OccupancyGrid) -> None:
        if self.info is None:
            return
        objects = convert_or_log(self, 'bad_state', '/objects', cv.msg_to_objects, msg,
                                 self.info)
        if objects is None:
            return
        self.objects[cv.stamp_to_ns(msg.header.stamp)] = objects
        while len(self.objects) > 8:          # a few states: poses may come a little later
            self.objects.pop(next(iter(self.objects)))

    def on_poses(self, msg: PoseArray) -> None:
        if self.info is None:
            return
        positions = convert_or_log(self, 'bad_state', '/agents/poses',
                                   cv.pose_array_to_positions, msg, self.info)
        if positions is None:
            return
        objects = self.objects.pop(cv.stamp_to_ns(msg.header.stamp), None)
        if objects is None and self.objects:
            objects = self.objects[next(reversed(self.objects))]   # the newest there is
        self.markers.add_state(positions, objects)
        self.counters['states'] += 1
        if self.markers.due(time.monotonic()):
            self.pub.publish(self.markers.build(self.info, positions, self.goals, self.dcs,
                                                self.frame, msg.header.stamp))


def main(args=None):
    spin_single_node(VizNode, 'viz', args)


if __name__ == '__main__':
    main()
