"""fleet_bridge with stand-in robots over loopback DDS: a map_server map at 0.05 m, robots that
collect tasks inside their DCs, a DC change that re-directs one, a robot that stops
responding skipped without stalling the others, and bad input that leaves it serving."""

import os
import signal
import sys

from geometry_msgs.msg import Pose, PoseArray, PoseStamped
import yaml

from sfda_ros.ros import qos

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'core'))
from test_maps import room, write_map  # noqa: E402, I100 - the map writer of the core tests

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CELL = 0.5
ORIGIN = (-2.0, -1.0)         # the map's lower-left corner in the map frame


def facility(tmp_path):
    """An 8 m x 4 m room at 0.05 m (160 x 80 px): 16 x 8 cells of 0.5 m, walls on the border."""
    return write_map(tmp_path, room(160, 80, wall=3), resolution=0.05,
                     origin=(*ORIGIN, 0.0))


def centre(x, y):
    return ORIGIN[0] + (x + 0.5) * CELL, ORIGIN[1] + (y + 0.5) * CELL


def fleet_file(tmp_path, names=('r0', 'r1', 'r2'), **fields):
    robots = [{'name': n, 'pose_type': 'amcl' if k == 1 else 'odometry'}
              for k, n in enumerate(names)]
    data = {'robots': robots, 'goal_timeout': 4.0, 'pose_timeout': 1.5, **fields}
    path = tmp_path / 'fleet.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


def scenario_file(tmp_path, dcs):
    path = tmp_path / 'team.yaml'
    path.write_text(yaml.safe_dump({'name': 'team', 'cases': [{'name': 'team', 'dcs': dcs}]}))
    return str(path)


def tasks_msg(cells):
    msg = PoseArray()
    msg.header.frame_id = 'map'
    for x, y in cells:
        pose = Pose()
        pose.position.x, pose.position.y = centre(x, y)
        msg.poses.append(pose)
    return msg


class Status:
    """The latest /fleet/status (sfda_ros/FleetStatus)."""

    def __init__(self, ros):
        from sfda_ros.msg import FleetStatus
        self.last = None
        ros.node.create_subscription(FleetStatus, '/fleet/status', self.store, qos.STATE)

    def store(self, msg):
        self.last = msg

    def counter(self, name):
        if self.last is None or name not in self.last.counter_names:
            return 0
        return self.last.counter_values[list(self.last.counter_names).index(name)]

    def robot(self, name):
        if self.last is None:
            return None
        r = next(r for r in self.last.robots if r.name == name)
        return {'state': r.state, 'cell': [r.cell_x, r.cell_y], 'tasks_done': r.tasks_done,
                'tasks_done_in_dc': r.tasks_done_in_dc, 'goals': r.goals}


def start_fleet(ros, tmp_path, starts, dcs, tasks_pub=None, groups=None):
    """The bridge, a stand-in robot per start cell, the manager and the policies: one composed
    process, or one per group of agent ids (`groups`, the scale-out layout)."""
    ros.start('fleet_bridge_node', params={'fleet': fleet_file(tmp_path),
                                           'map': facility(tmp_path), 'cell_size': CELL})
    robots = {}
    for k, (x, y) in enumerate(starts):
        px, py = centre(x, y)
        robots[f'r{k}'] = ros.start('standin_robot_node', ns=f'/r{k}', params={
            'x': px, 'y': py, 'speed': 2.0, 'pose_type': 'amcl' if k == 1 else 'odometry'})
    ros.start('manager_node', params={'scenario': scenario_file(tmp_path, dcs),
                                      'n_agents': len(starts)})
    for group in groups or [range(len(starts))]:
        ros.start('policy_node', extra=['--agents', ','.join(str(k) for k in group)])
    return robots


def test_policy_groups_in_separate_processes_drive_one_fleet(ros, tmp_path):
    """Scale-out (docs/FLEET.md): one bridge, the policies split over two processes (agent 0;
    agents 1 and 2), each taking the state once for its group. Every robot collects in its
    DC."""
    status = Status(ros)
    pub = ros.node.create_publisher(PoseArray, '/tasks', qos.LATCHED)
    pub.publish(tasks_msg([(x, y) for x in range(1, 15, 2) for y in (2, 5)]))
    start_fleet(ros, tmp_path, [(3, 3), (12, 3), (7, 4)], ['half0', 'half1', 'entire'],
                groups=[[0], [1, 2]])

    def done(name):
        robot = status.robot(name)
        return robot['tasks_done_in_dc'] if robot else 0
    assert ros.spin_until(lambda: all(done(r) >= 1 for r in ('r0', 'r1', 'r2')), 90), \
        (status.last, ros.logs())
    for name in ('r0', 'r1'):
        robot = status.robot(name)
        assert robot['tasks_done'] == robot['tasks_done_in_dc'], robot
    # /fleet/asking: the policies of driving robots skip a state, so answers the bridge must
    # ignore are rare once the requests' readers are matched (each state asks about one robot
    # of three: without the requests the other two answer it, twice as many ignored answers
    # as forwarded goals)
    forwarded, ignored = status.counter('goal_forward'), status.counter('goal_not_waiting')
    assert ros.spin_until(lambda: status.counter('goal_forward') >= forwarded + 12, 90), \
        (status.last, ros.logs())
    more_forwarded = status.counter('goal_forward') - forwarded
    more_ignored = status.counter('goal_not_waiting') - ignored
    assert more_ignored <= more_forwarded / 3, (more_forwarded, more_ignored, status.last)


def test_standin_robots_collect_in_their_dcs_follow_a_dc_change_and_survive_a_dead_robot(
        ros, tmp_path):
    status = Status(ros)
    pub = ros.node.create_publisher(PoseArray, '/tasks', qos.LATCHED)
    left = [(x, y) for x in (2, 4, 6) for y in (2, 5)]
    right = [(x, y) for x in (9, 11, 13) for y in (2, 5)]
    pub.publish(tasks_msg(left + right))
    robots = start_fleet(ros, tmp_path, [(3, 3), (12, 3), (7, 4)],
                         ['half0', 'half1', 'entire'])

    def done(name, key='tasks_done_in_dc'):
        robot = status.robot(name)
        return robot[key] if robot else 0

    assert ros.spin_until(lambda: done('r0') >= 2 and done('r1') >= 2, 60), \
        (status.last, ros.logs())
    for name in ('r0', 'r1'):
        robot = status.robot(name)
        assert robot['tasks_done'] == robot['tasks_done_in_dc'], robot   # only in their DCs
        assert robot['goals'] > 0

    # Re-direct r0 (by robot name) to the right half, where new tasks wait (r1 may have done
    # the first ones): it drives there.
    pub.publish(tasks_msg([(x, y) for x in range(8, 15) for y in range(1, 7)]))
    code, out = ros.run('dc_cli', ['r0', 'right', '--fleet', fleet_file(tmp_path),
                                   '--timeout', '20'], timeout=60)
    assert code == 0, out
    assert ros.spin_until(lambda: status.robot('r0')['cell'][0] >= 8, 40), \
        (status.last, ros.logs())

    # r2 stops responding (its process frozen): the bridge marks it stale, the others go on.
    os.killpg(robots['r2'].popen.pid, signal.SIGSTOP)
    try:
        assert ros.spin_until(lambda: status.robot('r2')['state'] == 'stale', 20), status.last
        before = done('r0') + done('r1')
        pub.publish(tasks_msg(right + [(x, 6) for x in range(8, 15)]))
        assert ros.spin_until(lambda: done('r0') + done('r1') >= before + 2, 60), \
            (status.last, ros.logs())
    finally:
        os.killpg(robots['r2'].popen.pid, signal.SIGCONT)
    assert ros.spin_until(lambda: status.robot('r2')['state'] != 'stale', 20), status.last


def test_bad_input_gets_a_line_and_the_bridge_keeps_serving(ros, tmp_path):
    status = Status(ros)
    bridge = ros.start('fleet_bridge_node', params={
        'fleet': fleet_file(tmp_path, names=('r0',)), 'map': facility(tmp_path),
        'cell_size': CELL})
    px, py = centre(3, 3)
    ros.start('standin_robot_node', ns='/r0', params={'x': px, 'y': py, 'speed': 2.0})
    ros.start('manager_node', params={'scenario': scenario_file(tmp_path, ['entire']),
                                      'n_agents': 1})
    ros.start('policy_node', extra=['--agents', '0'])
    assert ros.spin_until(lambda: status.last is not None and
                          status.robot('r0')['state'] != 'no_pose', 30), ros.logs()
    # A pose in another frame, bytes that are no pose, a task off the map, a goal for an agent
    # not in the fleet.
    from nav_msgs.msg import Odometry
    odom = ros.node.create_publisher(Odometry, '/r0/odom', qos.STATE)
    wrong = Odometry()
    wrong.header.frame_id = 'odom'
    tasks = ros.node.create_publisher(PoseArray, '/tasks', qos.LATCHED)
    far = tasks_msg([(4, 4)])
    far.poses[0].position.x = 100.0
    foreign = ros.node.create_publisher(PoseStamped, '/agent_5/goal_pose', qos.STATE)
    ros.spin_until(lambda: odom.get_subscription_count() > 0 and
                   foreign.get_subscription_count() >= 0, 10)
    for _ in range(3):
        odom.publish(wrong)
        ros.spin_for(0.1)
    odom.publish(b'\x00\x01\x00\x00' + bytes(8))     # serialized, but cut short: not a pose
    tasks.publish(far)
    foreign.publish(PoseStamped())
    assert bridge.wait_for_output("pose in frame 'odom'", 15), bridge.output()
    assert bridge.wait_for_output('r0: unreadable pose', 15), bridge.output()
    assert bridge.wait_for_output('off the map or on a wall', 15), bridge.output()
    assert bridge.wait_for_output('/agent_5/goal_pose', 15), bridge.output()
    # ... and it still serves r0: a good task gets collected.
    tasks.publish(tasks_msg([(6, 5)]))
    assert ros.spin_until(lambda: status.robot('r0')['tasks_done'] >= 1, 40), \
        (status.last, ros.logs())
    assert bridge.popen.poll() is None


def test_bad_files_stop_the_bridge_with_one_line(ros, tmp_path):
    def bridge(fleet, map_path):
        return ros.run('fleet_bridge_node', ['--ros-args', '-p', f'fleet:={fleet}', '-p',
                                             f'map:={map_path}'])

    def map_file(name, **fields):
        path = tmp_path / name
        path.write_text(yaml.safe_dump({'origin': [0, 0, 0], **fields}))
        return path
    good_map, good_fleet = facility(tmp_path), fleet_file(tmp_path)
    for fleet, map_path, message in [
            ('/no/fleet.yaml', good_map, 'does not exist'),
            (good_fleet, map_file('broken.yaml', image='none.pgm', resolution=0.05),
             'does not exist'),
            (good_fleet, map_file('zero.yaml', image='facility.pgm', resolution=0),
             'resolution = 0')]:
        code, out = bridge(fleet, map_path)
        assert code == 2 and message in out, (fleet, map_path, out)


def test_sim_plays_on_a_map_server_map_and_takes_a_polygon_dc(ros, tmp_path):
    from nav_msgs.msg import OccupancyGrid
    import numpy as np
    from sfda_ros.ros import conversions as cv
    got = {}
    ros.node.create_subscription(OccupancyGrid, '/map', lambda m: got.setdefault('map', m),
                                 qos.LATCHED)
    ros.node.create_subscription(OccupancyGrid, '/agent_1/dc',
                                 lambda m: got.__setitem__('dc', m), qos.LATCHED)
    ros.start('sim_node', params={'map': facility(tmp_path), 'cell_size': CELL, 'n_agents': 2,
                                  'action_timeout': 1.0, 'max_rate_hz': 20.0})
    ros.start('policy_node', extra=['--agents', '0,1'])
    assert ros.spin_until(lambda: 'map' in got, 20), ros.logs()
    info = got['map'].info
    assert (info.width, info.height) == (16, 8) and abs(info.resolution - CELL) < 1e-6
    assert (info.origin.position.x, info.origin.position.y) == ORIGIN
    walls = cv.msg_to_walls(got['map'])
    assert walls[0].all() and (np.argwhere(walls[1:-1, 1:-1]) + 1).tolist() == [[2, 1]]  # pillar
    # The room's right half, x in [2, 6) m, y in [-1, 3) m: cells x 8..15 (walls included).
    code, out = ros.run('dc_cli', ['agent_1', '--polygon', '2,-1', '6,-1', '6,3', '2,3',
                                   '--timeout', '5'], timeout=40)
    assert code == 0, out
    assert ros.spin_until(lambda: 'dc' in got, 10)
    dc = cv.msg_to_dc(got['dc'], info)
    assert dc[8:].all() and not dc[:8].any()
    code, out = ros.run('dc_cli', ['agent_1', '--polygon', '50,50', '51,50', '51,51',
                                   '--timeout', '5'], timeout=40)
    assert code == 2 and 'covers no cell of the map' in out, out
    code, out = ros.run('dc_cli', ['robot_z', 'left', '--fleet', fleet_file(tmp_path)],
                        timeout=40)
    assert code == 2 and "robot 'robot_z' is not in the fleet file" in out, out


def test_bridge_tiles_a_live_map_topic(ros, tmp_path):
    from nav_msgs.msg import OccupancyGrid
    import numpy as np
    from sfda_ros.ros import conversions as cv
    fine = np.zeros((160, 80), dtype=np.int8)            # [x, y] at 0.05 m
    fine[:3], fine[-3:], fine[:, :3], fine[:, -3:] = 100, 100, 100, 100
    fine[40:45, 40:45] = -1                              # unknown -> wall at cell (4, 4)
    live = cv.grid_to_msg(fine, cv.make_info(fine.shape, 0.05, ORIGIN))
    pub = ros.node.create_publisher(OccupancyGrid, '/facility_map', qos.LATCHED)
    pub.publish(live)
    got = {}
    ros.node.create_subscription(OccupancyGrid, '/map', lambda m: got.setdefault('map', m),
                                 qos.LATCHED)
    ros.start('fleet_bridge_node', params={'fleet': fleet_file(tmp_path),
                                           'map_topic': '/facility_map', 'cell_size': CELL})
    assert ros.spin_until(lambda: 'map' in got, 20), ros.logs()
    walls = cv.msg_to_walls(got['map'])
    assert walls.shape == (16, 8) and walls[4, 4] and not walls[5, 5]
    assert abs(got['map'].info.origin.position.x - ORIGIN[0]) < 1e-9


def test_a_per_agent_checkpoint_refuses_another_team_size_in_one_line(ros):
    ros.start('sim_node', params={'n_agents': 3, 'action_timeout': 1.0})
    policy = ros.start('policy_node', ns='/agent_0', params={
        'policy': 'checkpoint',
        'checkpoint': os.path.join(REPO_ROOT, 'models', 'sfda7_iqn.pt')})
    assert policy.popen.wait(60) == 3, policy.output()
    assert 'cannot drive a team of 3' in policy.output(), policy.output()


def walkthrough_lines():
    """The command lines of docs/FLEET.md's walk-through block, as written."""
    with open(os.path.join(REPO_ROOT, 'docs', 'FLEET.md'), encoding='utf-8') as stream:
        text = stream.read()
    block = text.split('<!-- walkthrough')[1].split('```bash\n', 1)[1].split('```', 1)[0]
    return [line for line in block.splitlines() if line.strip() and not line.startswith('#')]


def test_the_walkthrough_runs_as_written(ros):
    """docs/FLEET.md's walk-through, line by line (background lines as processes; the `dc`
    re-direction once every robot has collected): the shipped default gives way to the
    map-independent policy on the facility, the robots collect tasks, and robot_c, sent to
    the hall, drives there and collects inside it."""
    import shlex
    import subprocess
    status = Status(ros)
    lines = walkthrough_lines()
    assert [shlex.split(line)[0] for line in lines] == [
        'standin_robot', 'standin_robot', 'standin_robot', 'fleet_bridge', 'manager', 'policy',
        'standin_tasks', 'dc']
    procs = {}
    ROBOTS = ('robot_a', 'robot_b', 'robot_c')

    def done(name, key='tasks_done'):
        robot = status.robot(name)
        return robot[key] if robot else 0
    for line in lines:
        words = shlex.split(line.rstrip().rstrip('&'))
        if line.rstrip().endswith('&'):
            procs[words[0]] = ros.start(words[0], extra=words[1:], bare=True)
            continue
        assert ros.spin_until(lambda: all(done(r) >= 1 for r in ROBOTS), 150), \
            ([status.robot(r) for r in ROBOTS], ros.logs())
        redirect = subprocess.run([sys.executable, '-m', 'sfda_ros.launcher', *words],
                                  cwd=REPO_ROOT, env=ros.env, capture_output=True, text=True,
                                  timeout=60)
        assert redirect.returncode == 0, redirect.stdout + redirect.stderr
    assert 'taking the shipped map-independent sfda7_anymap.pt' in procs['policy'].output()
    before = done('robot_c', 'tasks_done_in_dc')

    def in_hall():                      # the polygon's cells: x 1..19, y 1..14
        cell = status.robot('robot_c')['cell']
        return cell[0] <= 19 and cell[1] <= 14
    assert ros.spin_until(lambda: in_hall() and done('robot_c', 'tasks_done_in_dc') > before,
                          150), ([status.robot(r) for r in ROBOTS], ros.logs())
    assert all(proc.popen.poll() is None for proc in procs.values()), ros.logs()


def test_only_the_first_robots_topics_carry_qos_event_handlers(ros, tmp_path):
    """Every QoS event handler is one more entity in each wait set the executor builds: the
    bridge keeps rclpy's warnings (incompatible QoS or type) on robot 0's topics only, and a
    composed policy process on its first node's (qos.endpoint_events)."""
    import rclpy
    from rclpy.parameter import Parameter
    from sfda_ros.ros.fleet_bridge_node import FleetBridge
    from sfda_ros.ros.policy_node import PolicyNode
    names = ('r0', 'r1', 'r2', 'r3')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros.domain)
    try:
        bridge = FleetBridge(context=context, parameter_overrides=[
            Parameter('fleet', value=fleet_file(tmp_path, names)),
            Parameter('map', value=facility(tmp_path)), Parameter('cell_size', value=CELL)])
        handlers = {}
        for endpoint in list(bridge.subscriptions) + list(bridge.publishers):
            topic = endpoint.topic_name
            handlers[topic] = handlers.get(topic, 0) + len(endpoint.event_handlers)
        robot_topics = {n: [t for t in handlers if t.startswith(f'/{n}/') or
                            t.startswith(f'/agent_{k}/')] for k, n in enumerate(names)}
        assert all(robot_topics[n] for n in names), handlers
        assert all(handlers[t] > 0 for t in robot_topics['r0']), handlers
        assert all(handlers[t] == 0 for n in names[1:] for t in robot_topics[n]), handlers
        first, second = (PolicyNode(subscribe_state=False, warn_events=k == 0, context=context,
                                    namespace=f'/agent_{k}',
                                    parameter_overrides=[Parameter('policy', value='greedy')])
                         for k in range(2))
        assert all(len(s.event_handlers) > 0 for s in first.subscriptions)
        assert all(len(s.event_handlers) == 0 for s in second.subscriptions)
        assert len(second.pub_goal.event_handlers) == 0 < len(first.pub_goal.event_handlers)
        for node in (bridge, first, second):
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_status_splits_the_latency_of_first_answers_from_answers_after_a_refusal(ros, tmp_path):
    """/fleet/status's goal latency covers every goal after a robot reached its last one; the
    first-answer figures leave out the goals a refused answer (here a hold) came before: by the
    game's rule the robot then waits the tracker's retry (0.2 s) before it is asked again, which
    is no time the decision pipeline spent. Robot r0 holds once on its way, r1 never."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from sfda_ros.msg import DecisionRequest
    from sfda_ros.ros import conversions as cv
    path = tmp_path / 'two.yaml'
    path.write_text(yaml.safe_dump({'robots': [{'name': 'r0'}, {'name': 'r1'}],
                                    'goal_timeout': 30.0, 'pose_timeout': 5.0}))
    ros.start('fleet_bridge_node', params={'fleet': str(path), 'map': facility(tmp_path),
                                           'cell_size': CELL})
    status = Status(ros)
    node = ros.node
    info = cv.make_info((16, 8), CELL, ORIGIN)        # the facility's game grid
    cells = {0: (3, 3), 1: (10, 3)}
    # what each robot's policy answers from a cell (r0: a move, a hold, a move; r1: two moves)
    plans = {0: {(3, 3): (4, 3), (5, 3): None}, 1: {(10, 3): (11, 3), (11, 3): (12, 3),
                                                    (12, 3): None}}
    held = []
    odom = [node.create_publisher(Odometry, f'/r{k}/odom', qos.STATE) for k in range(2)]
    answers = [node.create_publisher(PoseStamped, f'/agent_{k}/goal_pose', qos.STATE)
               for k in range(2)]
    asked = {}

    def publish_poses():
        for k in range(2):
            msg = Odometry()
            msg.header.frame_id = 'map'
            msg.pose.pose.position.x, msg.pose.pose.position.y = centre(*cells[k])
            odom[k].publish(msg)

    def on_goal(k, msg):            # the robot is there at once
        cells[k] = cv.point_to_cell(msg.pose.position.x, msg.pose.position.y, info)
        publish_poses()

    def on_asking(msg):
        stamp, agents, _reserved = cv.msg_to_decision_request(msg)
        asked[stamp] = agents

    def on_state(msg):
        stamp = cv.stamp_to_ns(msg.header.stamp)
        for k in sorted(asked.pop(stamp, ())):
            x, y = cv.point_to_cell(msg.poses[k].position.x, msg.poses[k].position.y, info)
            if k == 0 and (x, y) == (4, 3):
                target = (4, 3) if not held else (5, 3)      # hold once, then move on
                held.append(stamp)
            else:
                target = plans[k].get((x, y))
            if target is not None:
                answers[k].publish(cv.goal_to_msg(target, info, msg.header.stamp))

    for k in range(2):
        node.create_subscription(PoseStamped, f'/r{k}/goal_pose',
                                 lambda msg, k=k: on_goal(k, msg), qos.STATE)
    node.create_subscription(DecisionRequest, cv.ASKING_TOPIC, on_asking, qos.STATE)
    node.create_subscription(PoseArray, '/agents/poses', on_state, qos.STATE)
    node.create_timer(0.1, publish_poses)
    assert ros.spin_until(lambda: cells == {0: (5, 3), 1: (12, 3)}, 60), (cells, ros.logs())
    assert ros.spin_until(lambda: status.last is not None and
                          status.last.goal_latency_count == 2, 30), (status.last, ros.logs())
    last = status.last
    assert status.counter('goal_hold') >= 1, last
    assert last.goal_latency_first_count == 1, last       # r1's second goal only
    # r0's second goal came after its hold: at least the retry later than its arrival
    assert last.goal_latency_p95_ms > last.goal_latency_first_p95_ms, last
    assert last.goal_latency_p95_ms >= 0.95 * 200.0, last
