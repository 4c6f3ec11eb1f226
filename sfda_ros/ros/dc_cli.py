"""`dc`: re-direct one agent by publishing its DC, then exit once it is delivered.

    ros2 run sfda_ros dc agent_2 lower          # entire | half0..3 | left | right | lower | upper
    ros2 run sfda_ros dc agent_2 --rect 0 0 23 11
    ros2 run sfda_ros dc agent_2 --image area.png   # map-sized PGM / PNG, dark = in the DC
    ros2 run sfda_ros dc agent_2 --image area.yaml  # drawn over the 0.05 m map: map_server YAML
    ros2 run sfda_ros dc agent_2 --polygon 0,0 4.5,0 4.5,3 0,3      # map-frame metres
    ros2 run sfda_ros dc robot_a upper --fleet config/fleet.yaml    # a robot name

A polygon's cells are those with at least half of their 4 x 4 sample points inside it (the
rule for any DC not drawn on the game grid); one that covers no cell of the map is refused.

It waits for the latched /map (size, resolution, origin), builds the DC with the core's DC
library, publishes it latched on /agent_i/dc (100 in the DC, 0 outside) and exits 0 once the
subscribers (manager, policy, sim) acknowledged it and the manager re-latched it (or, with no
manager, after --timeout). It waits until every subscription the graph knows is matched (stable
for 0.5 s), and stays --linger s more for late subscribers. Exit 1: no /map, no subscriber or no
acknowledgement within --timeout (the message says which); exit 2: bad arguments or DC.
"""

from __future__ import annotations

import argparse
import re
import sys
import time

from geometry_msgs.msg import PoseArray
from nav_msgs.msg import OccupancyGrid
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException

from sfda_ros.core.dc import (DC_NAMES, DCError, image_dc, named_dc, polygon_dc, rect_dc,
                              world_image_dc)
from sfda_ros.core.fleet import FleetError, load_fleet
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog='dc', description='Publish a destination channel (DC) for one agent.')
    parser.add_argument('agent', help='agent_<i>, /agent_<i>, <i>, or a robot name of --fleet')
    parser.add_argument('name', nargs='?', help=f'named DC: {", ".join(DC_NAMES)}')
    parser.add_argument('--rect', nargs=4, type=int, metavar=('X0', 'Y0', 'X1', 'Y1'),
                        help='rectangle of cells, inclusive')
    parser.add_argument('--image', help='PGM / PNG image the size of the map, or a map_server '
                        'YAML (image, resolution, origin) of one drawn on another grid; dark '
                        'pixels are in')
    parser.add_argument('--polygon', nargs='+', metavar='X,Y',
                        help='polygon vertices in map-frame metres (at least 3)')
    parser.add_argument('--fleet', help='fleet YAML: resolves a robot name to its agent id')
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='seconds to wait for /map and for delivery (default 10)')
    parser.add_argument('--linger', type=float, default=1.0,
                        help='seconds to stay after delivery for late subscribers (default 1)')
    args = parser.parse_args(_protect_vertices(argv))
    if args.polygon:
        args.polygon = [v.strip() for v in args.polygon]
    given = [args.name is not None, args.rect is not None, args.image is not None,
             args.polygon is not None]
    if sum(given) != 1:
        parser.error('give exactly one of: a DC name, --rect X0 Y0 X1 Y1, --image FILE, '
                     '--polygon X,Y X,Y X,Y ...')
    match = re.fullmatch(r'/?(?:agent_)?(\d+)', args.agent)
    if match:
        args.agent_id = int(match.group(1))
    elif args.fleet:
        try:
            args.agent_id = load_fleet(args.fleet).agent_of(args.agent)
        except FleetError as exc:
            parser.error(str(exc))
    else:
        parser.error(f'agent {args.agent!r}: expected agent_<i> (e.g. agent_2), or a robot '
                     'name with --fleet FILE')
    return args


def _protect_vertices(argv):
    """Let `--polygon -1.5,2 ...` through argparse (a leading '-' reads as an option): the
    vertices after --polygon get a leading space, stripped again after parsing."""
    out, in_polygon = [], False
    for token in argv:
        if in_polygon and re.fullmatch(r'-[\d.]+,\s*-?[\d.]+', token):
            token = ' ' + token
        elif token.startswith('-') and not re.fullmatch(r'-?[\d.]+,\s*-?[\d.]+', token):
            in_polygon = token == '--polygon'
        out.append(token)
    return out


def build_dc(args, info):
    """(X, Y) bool DC for the map described by MapMetaData `info`."""
    shape = cv.info_shape(info)
    if args.name is not None:
        return named_dc(args.name, shape)
    if args.rect is not None:
        return rect_dc(shape, *args.rect)
    origin = (info.origin.position.x, info.origin.position.y)
    if args.polygon is not None:
        return polygon_dc(args.polygon, shape, info.resolution, origin)
    if args.image.endswith(('.yaml', '.yml')):
        return world_image_dc(args.image, shape, info.resolution, origin)
    return image_dc(args.image, shape)


def describe(args) -> str:
    if args.name is not None:
        return args.name
    if args.rect is not None:
        return 'rect ' + ' '.join(map(str, args.rect))
    if args.polygon is not None:
        return 'polygon ' + ' '.join(args.polygon)
    return f'image {args.image}'


def all_matched(node, pub, topic: str, settle: float = 0.5, _seen={}) -> bool:
    """True once every subscription the graph knows on `topic` is matched to `pub`, and that
    has held for `settle` s (discovery of the other participants goes on meanwhile)."""
    matched = pub.get_subscription_count()
    ok = matched > 0 and matched >= node.count_subscribers(topic)
    now = time.monotonic()
    if not ok:
        _seen.pop(topic, None)
        return False
    return now - _seen.setdefault(topic, now) >= settle


def spin_until(node, predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        rclpy.spin_once(node, timeout_sec=0.05)
    return predicate()


def run(args) -> int:
    node = rclpy.create_node('dc_cli')
    log = node.get_logger()
    topic = f'/agent_{args.agent_id}/dc'
    got = {}
    node.create_subscription(OccupancyGrid, '/map', lambda m: got.setdefault('map', m),
                             qos.LATCHED)
    node.create_subscription(PoseArray, '/agents/poses', lambda m: got.setdefault('poses', m),
                             qos.STATE)
    try:
        if not spin_until(node, lambda: 'map' in got, args.timeout):
            print(f'dc: no /map within {args.timeout:.0f} s: is the sim running (same '
                  'ROS_DOMAIN_ID)?', file=sys.stderr)
            return 1
        info = got['map'].info
        try:
            dc = build_dc(args, info)
        except DCError as exc:
            print(f'dc: {exc}', file=sys.stderr)
            return 2
        if not dc.any():
            log.warning(f'the DC for agent_{args.agent_id} holds no cell: it earns nothing')
        pub = node.create_publisher(OccupancyGrid, topic, qos.LATCHED)
        if not spin_until(node, lambda: all_matched(node, pub, topic), args.timeout):
            print(f'dc: nobody subscribes to {topic} within {args.timeout:.0f} s: agent_'
                  f'{args.agent_id} is not part of the team (no manager, policy or sim for it)',
                  file=sys.stderr)
            return 1
        spin_until(node, lambda: 'poses' in got, 1.0)
        if 'poses' in got and args.agent_id >= len(got['poses'].poses):
            print(f'dc: agent_{args.agent_id} is not in the team of {len(got["poses"].poses)} '
                  f'(agents 0..{len(got["poses"].poses) - 1})', file=sys.stderr)
            return 1
        # Our message carries the wall time; the manager re-latches the DC with another stamp:
        # seeing that is proof that the assignment was adopted.
        msg = cv.dc_to_msg(dc, info, node.get_clock().now().to_msg())
        ours = (bytes(msg.data), cv.stamp_to_ns(msg.header.stamp))
        adopted = []

        def on_dc(echo):
            if bytes(echo.data) == ours[0] and cv.stamp_to_ns(echo.header.stamp) != ours[1]:
                adopted.append(True)
        node.create_subscription(OccupancyGrid, topic, on_dc, qos.LATCHED_READER)
        pub.publish(msg)
        # Latched: subscribers that match late still get it while this process lives.
        if not pub.wait_for_all_acked(Duration(seconds=args.timeout)):
            print(f'dc: {topic} was not acknowledged within {args.timeout:.0f} s',
                  file=sys.stderr)
            return 1
        what = f'dc: {topic} <- {describe(args)} ({int(dc.sum())} of {dc.size} cells)'
        if spin_until(node, lambda: bool(adopted), args.timeout):
            spin_until(node, lambda: False, args.linger)   # late subscribers get it too
            print(f'{what}: adopted (re-latched by the manager), '
                  f'{pub.get_subscription_count()} subscriber(s)')
            return 0
        print(f'{what}: delivered to {pub.get_subscription_count()} subscriber(s); no manager '
              f're-latched it within {args.timeout:.0f} s (is one running?)')
        return 0
    finally:
        node.destroy_node()


def main(args=None):
    argv = sys.argv if args is None else args
    parsed = parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    code = 1
    try:
        code = run(parsed)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130
    finally:
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == '__main__':
    main()
