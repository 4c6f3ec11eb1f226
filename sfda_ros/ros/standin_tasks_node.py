"""`standin_tasks`: what a task source (a warehouse management system, say) does for the fleet
bridge, without one.

    ros2 run sfda_ros standin_tasks --ros-args -p count:=12

Keeps `count` tasks open on random free cells of the game grid: it reads the bridge's `/map`
and `/objects` (the open tasks) and, whenever fewer than `count` are open, publishes on
`topic` (geometry_msgs/PoseArray, the bridge's `tasks_topic`) the open tasks plus new ones at
the centres of free cells (core.fleet.top_up_tasks), at most once per `period` s. Seeded: the
same seed and the same collections give the same tasks.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseArray
from nav_msgs.msg import OccupancyGrid
import numpy as np
from rclpy.node import Node

from sfda_ros.core.fleet import top_up_tasks
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos
from sfda_ros.ros.logs import log_limited
from sfda_ros.ros.parameters import check, declare
from sfda_ros.ros.process import spin_single_node

PARAMETERS = {
    'count': (10, 'tasks kept open'),
    'period': (1.0, 's between two top-ups at most'),
    'seed': (0, 'draws the new tasks'),
    'topic': ('/tasks', "the bridge's tasks_topic"),
}


class StandinTasks(Node):
    """See the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('standin_tasks', **kwargs)
        p = declare(self, PARAMETERS)
        check(p['count'] >= 1, 'count', p['count'], '>= 1')
        check(p['period'] > 0, 'period', p['period'], '> 0')
        self.p = p
        self.rng = np.random.default_rng(p['seed'])
        self.info = self.walls = self.open = None
        self.published = 0
        self.pub = self.create_publisher(PoseArray, p['topic'], qos.STATE)
        self.create_subscription(OccupancyGrid, '/map', self.on_map, qos.LATCHED)
        self.create_subscription(OccupancyGrid, '/objects', self.on_objects, qos.STATE)
        self.create_timer(p['period'], self.on_tick)

    def on_map(self, msg: OccupancyGrid) -> None:
        self.info, self.walls = msg.info, cv.msg_to_walls(msg)
        self.frame = msg.header.frame_id or cv.MAP_FRAME
        self.open = np.zeros_like(self.walls)

    def on_objects(self, msg: OccupancyGrid) -> None:
        if self.info is None:
            return
        try:
            self.open = cv.msg_to_objects(msg, self.info)
        except ValueError as exc:
            log_limited(self, 'objects', f'/objects refused: {exc}', level='warning')

    def on_tick(self) -> None:
        if self.info is None or (self.published and self.open.sum() >= self.p['count']):
            return
        cells = top_up_tasks(self.open, self.walls, self.p['count'], self.rng)
        msg = PoseArray()
        msg.header.frame_id = self.frame
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.poses = [cv.cell_to_pose(int(x), int(y), self.info) for x, y in cells]
        self.pub.publish(msg)
        self.open = np.zeros_like(self.walls)
        self.open[cells[:, 0], cells[:, 1]] = True      # until the bridge's /objects says
        if not self.published:
            self.get_logger().info(f'{len(cells)} task(s) on the '
                                   f'{self.walls.shape[0]} x {self.walls.shape[1]} grid')
        self.published += 1


def main(args=None):
    spin_single_node(StandinTasks, 'standin_tasks', args)


if __name__ == '__main__':
    main()
