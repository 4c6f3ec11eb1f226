"""The markers of a team state (ros/markers.py, pure) and the viz node beside a running sim."""
import numpy as np
from visualization_msgs.msg import Marker, MarkerArray

from sfda_ros.core.dc import named_dc
from sfda_ros.core.world import load_world
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos
from sfda_ros.ros.markers import agent_colour, team_markers

SHAPE = load_world('central_room').shape
INFO = cv.make_info(SHAPE, resolution=0.5, origin=(10.0, -2.0))


def by_key(array):
    return {(m.ns, m.id): m for m in array.markers}


def test_one_cube_arrow_and_outline_per_agent_in_its_colour():
    positions = np.array([[0, 0], [10, 5]])
    goals = np.array([[1, 0], [-1, -1]])                 # agent 1 has no goal
    dcs = [named_dc('lower', SHAPE), np.ones(SHAPE, bool)]
    objects = np.zeros(SHAPE, bool)
    objects[3, 4] = objects[7, 8] = True
    markers = by_key(team_markers(INFO, positions, goals, dcs, objects,
                                  (np.array([[2, 2], [5, 5]]), np.array([0, 5])),
                                  trail_steps=10, frame='map'))
    cube = markers[('agents', 1)]
    assert cube.type == Marker.CUBE and cube.header.frame_id == 'map'
    assert (cube.pose.position.x, cube.pose.position.y) == cv.cell_to_point(10, 5, INFO)
    assert cube.color == agent_colour(1)
    arrow = markers[('goals', 0)]
    assert arrow.type == Marker.ARROW and arrow.color == agent_colour(0)
    start, end = arrow.points
    assert (start.x, start.y) == cv.cell_to_point(0, 0, INFO)
    assert (end.x, end.y) == cv.cell_to_point(1, 0, INFO)
    assert markers[('goals', 1)].action == Marker.DELETE
    outline = markers[('dc', 0)]
    assert outline.type == Marker.LINE_LIST and outline.color.b == agent_colour(0).b
    xs = [p.x for p in outline.points]
    ys = [p.y for p in outline.points]
    # the lower half's outline lies inside it (each edge moved inward along its normal)
    assert min(xs) >= INFO.origin.position.x and min(ys) >= INFO.origin.position.y
    assert max(xs) <= INFO.origin.position.x + SHAPE[0] * 0.5
    assert min(x for x in xs if x > INFO.origin.position.x) == 10.03   # the left edge, inset
    top = INFO.origin.position.y + named_dc('lower', SHAPE)[0].sum() * 0.5
    assert max(ys) <= top and any(abs(y - (top - 0.03)) < 1e-9 for y in ys)  # top edge, inset
    assert markers[('dc', 1)].action == Marker.DELETE    # entire: no outline
    cubes = markers[('objects', 0)]
    assert cubes.type == Marker.CUBE_LIST and len(cubes.points) == 2
    trail = markers[('collected', 0)]
    assert len(trail.points) == 2 and trail.colors[0].a > trail.colors[1].a


def test_no_objects_or_collections_delete_their_markers():
    markers = by_key(team_markers(INFO, np.array([[1, 1]]), None, [None],
                                  np.zeros(SHAPE, bool), (np.zeros((0, 2)), np.zeros(0))))
    assert markers[('objects', 0)].action == Marker.DELETE
    assert markers[('collected', 0)].action == Marker.DELETE
    assert markers[('dc', 0)].action == Marker.DELETE    # DC not known yet
    assert ('goals', 0) not in markers


def test_viz_node_draws_each_state_of_a_running_team(ros):
    """sim + manager + greedy policies + viz: the markers of a state put each agent's cube on
    its /agents/poses cell of the same stamp and outline the DCs of the instructed agents."""
    got = {'markers': [], 'poses': {}}
    ros.node.create_subscription(MarkerArray, '/sim/markers',
                                 lambda m: got['markers'].append(m), qos.STATE)

    def on_poses(msg):
        got['poses'][cv.stamp_to_ns(msg.header.stamp)] = msg
    from geometry_msgs.msg import PoseArray
    ros.node.create_subscription(PoseArray, '/agents/poses', on_poses, qos.STATE)
    viz = ros.start('viz_node')
    ros.start('sim_node', params={'episodes': 0, 'episode_steps': 200, 'action_timeout': 1.0,
                                  'max_rate_hz': 20.0})
    ros.start('manager_node', params={'scenario': 'exp2'})
    ros.start('policy_node', extra=['--agents', '0,1,2,3'], params={'policy': 'greedy'})

    def matched():
        for array in got['markers']:
            keyed = by_key(array)
            stamp = cv.stamp_to_ns(array.markers[0].header.stamp)
            if stamp in got['poses'] and all(('dc', i) in keyed for i in range(4)) and \
                    keyed[('dc', 1)].action == Marker.ADD and ('objects', 0) in keyed:
                return array, got['poses'][stamp]
        return None
    assert ros.spin_until(lambda: matched() is not None, 60), viz.output()
    array, poses = matched()
    keyed = by_key(array)
    for i, pose in enumerate(poses.poses):
        cube = keyed[('agents', i)].pose.position
        assert (cube.x, cube.y) == (pose.position.x, pose.position.y)
    assert keyed[('dc', 0)].action == Marker.DELETE      # exp2: agent 0 is uninstructed
    assert all(keyed[('dc', i)].action == Marker.ADD for i in (1, 2, 3))


def test_a_dc_latched_before_the_map_is_outlined(ros):
    """A latched DC reaches the viz node once, and may come before /map: it is kept and
    checked once the map is there."""
    from geometry_msgs.msg import PoseArray
    from nav_msgs.msg import OccupancyGrid
    info = cv.make_info(SHAPE)
    got = []
    ros.node.create_subscription(MarkerArray, '/sim/markers', got.append, qos.STATE)
    dc = ros.node.create_publisher(OccupancyGrid, '/agent_1/dc', qos.LATCHED)
    dc.publish(cv.dc_to_msg(named_dc('lower', SHAPE), info))
    viz = ros.start('viz_node', params={'n_agents': 2})
    assert viz.wait_for_output('waiting for /map', 30), viz.output()
    assert ros.spin_until(lambda: dc.get_subscription_count() > 0, 20)
    ros.spin_for(1.0)                              # the DC reaches it before /map
    world_map = ros.node.create_publisher(OccupancyGrid, '/map', qos.LATCHED)
    world_map.publish(cv.walls_to_msg(load_world('central_room').walls, info))
    objects = ros.node.create_publisher(OccupancyGrid, '/objects', qos.STATE)
    poses = ros.node.create_publisher(PoseArray, '/agents/poses', qos.STATE)
    assert ros.spin_until(lambda: poses.get_subscription_count() > 0 and
                          objects.get_subscription_count() > 0, 20)

    def outlined():
        stamp = cv.ns_to_stamp(len(got) * 100_000_000)
        objects.publish(cv.objects_to_msg(np.zeros(SHAPE, bool), info, stamp))
        poses.publish(cv.positions_to_pose_array(np.array([[1, 1], [5, 5]]), info, stamp))
        return any(by_key(a).get(('dc', 1)) is not None and
                   by_key(a)[('dc', 1)].action == Marker.ADD for a in got)
    assert ros.spin_until(outlined, 30), viz.output()


def test_viz_node_publishes_at_most_max_rate_hz_while_the_trail_takes_every_state(ros):
    """max_rate_hz 0.05 (one MarkerArray per 20 s): 30 states after the first array bring no
    second one, unless the machine is so loaded that 30 states take over 20 s."""
    from geometry_msgs.msg import PoseArray
    markers, poses = [], []
    ros.node.create_subscription(MarkerArray, '/sim/markers', markers.append, qos.STATE)
    ros.node.create_subscription(PoseArray, '/agents/poses', poses.append, qos.STATE)
    viz = ros.start('viz_node', params={'max_rate_hz': 0.05})
    ros.start('sim_node', params={'episodes': 0, 'action_timeout': 1.0, 'max_rate_hz': 20.0})
    ros.start('manager_node')
    ros.start('policy_node', extra=['--agents', '0,1,2,3'])
    assert ros.spin_until(lambda: markers, 60), viz.output()
    seen = len(poses)
    assert ros.spin_until(lambda: len(poses) >= seen + 30, 60), ros.logs()
    assert len(markers) <= 2, len(markers)


def test_the_sims_own_markers_follow_its_states(ros):
    """markers:=true: the sim publishes the MarkerArray itself (no viz process), each agent's
    cube on the cell of the /agents/poses of the same stamp, the instructed agents' DCs
    outlined."""
    from geometry_msgs.msg import PoseArray
    got = {'markers': [], 'poses': {}}
    ros.node.create_subscription(MarkerArray, '/sim/markers',
                                 lambda m: got['markers'].append(m), qos.STATE)
    ros.node.create_subscription(
        PoseArray, '/agents/poses',
        lambda m: got['poses'].__setitem__(cv.stamp_to_ns(m.header.stamp), m), qos.STATE)
    sim = ros.start('sim_node', params={'episodes': 0, 'action_timeout': 1.0,
                                        'max_rate_hz': 20.0, 'markers': True})
    ros.start('manager_node', params={'scenario': 'exp2'})
    ros.start('policy_node', extra=['--agents', '0,1,2,3'], params={'policy': 'greedy'})

    def matched():
        for array in got['markers']:
            keyed = by_key(array)
            stamp = cv.stamp_to_ns(array.markers[0].header.stamp)
            if stamp in got['poses'] and ('goals', 0) in keyed and \
                    all(keyed.get(('dc', i)) is not None and
                        keyed[('dc', i)].action == Marker.ADD for i in (1, 2, 3)):
                return keyed, got['poses'][stamp]
        return None
    assert ros.spin_until(lambda: matched() is not None, 60), sim.output()
    keyed, poses = matched()
    for i, pose in enumerate(poses.poses):
        cube = keyed[('agents', i)].pose.position
        assert (cube.x, cube.y) == (pose.position.x, pose.position.y)
    assert keyed[('dc', 0)].action == Marker.DELETE      # exp2: agent 0 is uninstructed
    assert keyed[('objects', 0)].type == Marker.CUBE_LIST
