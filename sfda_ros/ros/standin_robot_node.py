"""`standin_robot`: what nav2 and a robot do for the fleet bridge, without either.

    ros2 run sfda_ros standin_robot --ros-args -r __ns:=/robot_a -p x:=1.25 -p y:=0.75

Drives in a straight line toward the latest geometry_msgs/PoseStamped on `goal_pose` (in its
namespace) at `speed` m/s and publishes its pose at `rate_hz`: nav_msgs/Odometry on `odom`, or
geometry_msgs/PoseWithCovarianceStamped on `amcl_pose` with pose_type:=amcl, in `frame_id`
(the map frame: a stand-in has no odometry drift, so its odom is its map pose). It plans no
path and checks no obstacle: the policies move one game cell at a time, so a straight line is
what a navigator would drive. A goal in another frame is refused with a log line.
"""

from __future__ import annotations

import collections
import math

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

from sfda_ros.ros import qos
from sfda_ros.ros.logs import log_limited
from sfda_ros.ros.parameters import check, declare
from sfda_ros.ros.process import spin_single_node

PARAMETERS = {
    'x': (0.0, 'start x in the map frame (m)'),
    'y': (0.0, 'start y in the map frame (m)'),
    'speed': (1.0, 'm/s toward the goal'),
    'rate_hz': (20.0, 'pose messages per second (the motion is integrated at this rate)'),
    'pose_type': ('odometry', "'odometry' (odom) or 'amcl' (amcl_pose)"),
    'frame_id': ('map', 'frame of its poses and of the goals it accepts'),
}


class StandinRobot(Node):
    """See the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('standin_robot', **kwargs)
        p = declare(self, PARAMETERS)
        check(p['speed'] > 0 and math.isfinite(p['speed']), 'speed', p['speed'], '> 0')
        check(p['rate_hz'] > 0, 'rate_hz', p['rate_hz'], '> 0')
        check(p['pose_type'] in ('odometry', 'amcl'), 'pose_type', p['pose_type'],
              "'odometry' or 'amcl'")
        check(math.isfinite(p['x']) and math.isfinite(p['y']), 'x, y', (p['x'], p['y']),
              'finite')
        self.p = p
        self.counters = collections.Counter()
        self.x, self.y = p['x'], p['y']
        self.goal = None
        if p['pose_type'] == 'odometry':
            self.pub = self.create_publisher(Odometry, 'odom', qos.STATE)
        else:
            self.pub = self.create_publisher(PoseWithCovarianceStamped, 'amcl_pose', qos.STATE)
        self.create_subscription(PoseStamped, 'goal_pose', self.on_goal, qos.STATE)
        self.create_timer(1.0 / p['rate_hz'], self.on_tick)

    def on_goal(self, msg: PoseStamped) -> None:
        if msg.header.frame_id not in ('', self.p['frame_id']):
            expected = self.p['frame_id']
            log_limited(self, 'goal_frame', f'goal in frame {msg.header.frame_id!r}, expected '
                        f'{expected!r}; ignored', level='warning')
            return
        x, y = msg.pose.position.x, msg.pose.position.y
        if not (math.isfinite(x) and math.isfinite(y)):
            log_limited(self, 'goal_malformed', f'goal ({x}, {y}) is not finite; ignored')
            return
        self.goal = (x, y)
        self.counters['goals'] += 1

    def on_tick(self) -> None:
        if self.goal is not None:
            dx, dy = self.goal[0] - self.x, self.goal[1] - self.y
            dist = math.hypot(dx, dy)
            step = self.p['speed'] / self.p['rate_hz']
            if dist <= step:
                self.x, self.y = self.goal
                self.goal = None
            else:
                self.x += dx / dist * step
                self.y += dy / dist * step
        msg = Odometry() if self.p['pose_type'] == 'odometry' else PoseWithCovarianceStamped()
        msg.header.frame_id = self.p['frame_id']
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.pose.position.x, msg.pose.pose.position.y = self.x, self.y
        msg.pose.pose.orientation.w = 1.0
        self.pub.publish(msg)


def main(args=None):
    spin_single_node(StandinRobot, 'standin_robot', args)


if __name__ == '__main__':
    main()
