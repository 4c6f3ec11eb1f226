"""Bad input never kills a node nor corrupts its state: a log line, a counter, last good kept."""

import array
import json
import signal
import time

from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from std_msgs.msg import String

from sfda_ros.core.dc import aggregate_adc, named_dc
from sfda_ros.core.world import load_world
from sfda_ros.launcher import DUMP_STACKS
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos

WORLD = load_world('central_room')
SHAPE = WORLD.shape
INFO = cv.make_info(SHAPE)


def bad_dcs():
    """(label, message) of every malformed DC the issue lists."""
    good = cv.dc_to_msg(named_dc('upper', SHAPE), INFO)

    def variant(**change):
        msg = cv.dc_to_msg(named_dc('upper', SHAPE), INFO)
        for key, value in change.items():
            if key == 'origin_x':
                msg.info.origin.position.x = value
            elif key == 'yaw':
                msg.info.origin.orientation.z, msg.info.origin.orientation.w = value
            elif key == 'frame':
                msg.header.frame_id = value
            elif key == 'data':
                msg.data = value
            else:
                setattr(msg.info, key, value)
        return msg
    cells = SHAPE[0] * SHAPE[1]
    minus_one = np.frombuffer(good.data, np.int8).copy()
    minus_one[5] = -1
    big = np.frombuffer(good.data, np.int8).copy()
    big[7] = 127
    return [
        ('width', variant(width=48, data=array.array('b', bytes(48 * 25)))),
        ('height', variant(height=26, data=array.array('b', bytes(49 * 26)))),
        # On another grid (resolution or origin) a DC is resampled; these still fail there:
        ('rotated', variant(resolution=0.5, yaw=(0.7071068, 0.7071068))),
        ('off_the_map', variant(resolution=0.5, origin_x=500.0)),
        ('empty', variant(data=array.array('b'))),
        ('short', variant(data=array.array('b', bytes(cells - 1)))),
        ('minus_one', variant(data=array.array('b', minus_one.tobytes()))),
        ('127', variant(data=array.array('b', big.tobytes()))),
        ('nan_origin', variant(origin_x=float('nan'))),
        ('frame', variant(frame='odom')),
    ]


@pytest.mark.parametrize('module', ['policy_node', 'manager_node'])
def test_a_bad_dc_that_came_before_the_map_is_still_rejected(ros, module):
    """DCs latched before /map are checked once it has come, in arrival order: a good DC
    after a bad one does not hide the bad one's error line."""
    node = ros.start(module, ns='/agent_1' if module == 'policy_node' else None)
    bad, good = (ros.node.create_publisher(OccupancyGrid, '/agent_1/dc', qos.LATCHED)
                 for _ in range(2))
    good_dc = cv.dc_to_msg(named_dc('upper', SHAPE), INFO)
    for pub, msg in ((bad, bad_dcs()[0][1]), (good, good_dc)):
        pub.publish(msg)
        # its two readers (latched + live) matched and have it: the bad one arrives first
        assert ros.spin_until(lambda: pub.get_subscription_count() >= 2, 30), node.output()
        assert pub.wait_for_all_acked(Duration(seconds=10)), node.output()
    assert 'bad_dc' not in node.output()
    world = ros.node.create_publisher(OccupancyGrid, '/map', qos.LATCHED)
    world.publish(cv.walls_to_msg(WORLD.walls, INFO))
    assert node.wait_for_output('48 x 25 cells', 30), node.output()
    ros.spin_for(1.0)
    assert node.output().count('bad_dc #') == 1, node.output()
    assert node.popen.poll() is None


def test_bad_dcs_are_rejected_everywhere_and_state_stays(ros):
    episodes, adcs = [], []
    ros.node.create_subscription(String, '/sim/episode',
                                 lambda m: episodes.append(json.loads(m.data)), qos.EPISODE)
    ros.node.create_subscription(OccupancyGrid, '/agent_0/adc', adcs.append, qos.LATCHED)
    sim = ros.start('sim_node', params={'episodes': 0, 'episode_steps': 40,
                                        'action_timeout': 1.0, 'max_rate_hz': 40.0})
    manager = ros.start('manager_node', params={'scenario': 'exp2'})
    policies = ros.start('policy_node', extra=['--agents', '0,1,2,3'])
    assert ros.spin_until(lambda: len(adcs) >= 1, 30), ros.logs()
    pub = ros.node.create_publisher(OccupancyGrid, '/agent_1/dc', qos.LATCHED)
    # manager, sim and agent_1's policy each read /agent_1/dc twice (latched + live)
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 6, 20)
    cases = bad_dcs()
    for k, (_label, msg) in enumerate(cases, 1):
        pub.publish(msg)
        for proc in (manager, sim, policies):    # every node rejects every one of them
            if k <= 5:                           # then the lines are rate-limited
                # 30 s: on a loaded machine (CI run 1, with evaluations beside it) the composed
                # policies once took over 10 s to get to the message
                assert proc.wait_for_output(f'bad_dc #{k})', 30), (_label, proc.output())
        ros.spin_for(0.2)
    out = manager.output()
    for text in ('48 x 25 cells', '49 x 26 cells', 'origin orientation', 'covers no cell',
                 'empty data'):
        assert text in out, (text, out)
    # A flood of bad DCs (keep-last depth 1: a reader may miss some): every one that arrives
    # is counted, about one line per hundred printed.
    flood = cases[-1][1]
    for _ in range(300):
        pub.publish(flood)
        ros.spin_for(0.002)
    before = len(episodes)
    assert ros.spin_until(lambda: len(episodes) >= before + 2, 60), sim.output()
    total = episodes[-1]['counters'].get('bad_dc', 0)
    assert total > len(cases) + 100, episodes[-1]['counters']
    for proc in (manager, sim, policies):
        lines = [line for line in proc.output().splitlines() if 'bad_dc #' in line]
        assert 5 <= len(lines) <= 5 + 2 * (len(cases) + 300) // 100 + 2, (proc.label, lines)
    assert f'bad_dc #{total + 1})' not in sim.output()      # each counted once
    # Nothing changed: the ADC of agent 0 was never re-published, the game went on.
    assert len(adcs) == 1
    before = len(episodes)
    assert ros.spin_until(lambda: len(episodes) >= before + 1, 30), ros.logs()
    assert all(p.popen.poll() is None for p in ros.procs), ros.logs()
    # A good DC afterwards is adopted: the state was intact.
    pub.publish(cv.dc_to_msg(named_dc('upper', SHAPE), INFO))
    want = aggregate_adc(np.stack([named_dc(n, SHAPE) for n in
                                   ('entire', 'upper', 'half1', 'half2')]))[0]
    assert ros.spin_until(lambda: np.array_equal(cv.msg_to_grid(adcs[-1]), want), 10)


def test_dc_for_an_agent_outside_the_team_is_reported(ros):
    ros.start('sim_node', params={'episodes': 0, 'max_rate_hz': 40.0})
    manager = ros.start('manager_node', params={'scenario': 'exp2'})
    ros.start('policy_node', extra=['--agents', '0,1,2,3'])
    pub = ros.node.create_publisher(OccupancyGrid, '/agent_7/dc', qos.LATCHED)
    pub.publish(cv.dc_to_msg(named_dc('upper', SHAPE), INFO))
    assert manager.wait_for_output('/agent_7/dc: agent 7 is not in the team', 15), \
        manager.output()
    assert 'unknown_agent #1' in manager.output()


def test_bad_goals_are_rejected_and_the_agent_holds(ros):
    """The probe is agent 0's policy: not adjacent, future, stale, wrong frame, own cell."""
    episodes = []
    ros.node.create_subscription(String, '/sim/episode',
                                 lambda m: episodes.append(json.loads(m.data)), qos.EPISODE)
    states, stamps = [], set()

    def on_state(msg):                   # one entry per state (the sim may re-publish one)
        key = cv.stamp_to_ns(msg.header.stamp)
        if key not in stamps:
            stamps.add(key)
            states.append(msg)
    ros.node.create_subscription(PoseArray, '/agents/poses', on_state, qos.STATE)
    ros.node.create_subscription(OccupancyGrid, '/objects', lambda m: None, qos.STATE)
    goal = ros.node.create_publisher(__import__('geometry_msgs.msg').msg.PoseStamped,
                                     '/agent_0/goal_pose', qos.STATE)
    dc = ros.node.create_publisher(OccupancyGrid, '/agent_0/dc', qos.LATCHED)
    dc.publish(cv.dc_to_msg(named_dc('entire', SHAPE), INFO))
    sim = ros.start('sim_node', params={'n_agents': 1, 'episodes': 1, 'episode_steps': 6,
                                        'action_timeout': 1.0, 'record_trajectory': True})
    start = tuple(WORLD.start_cells[0])

    def wait_state(k):
        assert ros.spin_until(lambda: len(states) > k, 20), ros.logs()
        msg = states[k]
        return msg.header.stamp, tuple(cv.pose_array_to_positions(msg, INFO)[0])

    def send(cell, stamp, frame='map'):
        goal.publish(cv.goal_to_msg(cell, INFO, stamp, frame))

    stamp, here = wait_state(0)
    assert here == start
    send((here[0] + 2, here[1]), stamp)                      # not adjacent -> hold
    stamp, here = wait_state(1)
    future = cv.ns_to_stamp(cv.stamp_to_ns(stamp) + 100_000_000)
    send((here[0], here[1] + 1), future)                     # future -> rejected
    ros.spin_for(0.1)
    send((here[0], here[1] + 1), stamp)                      # valid: up
    stamp2, here = wait_state(2)                             # no answer: late -> hold
    stamp, here = wait_state(3)
    send((here[0] + 1, here[1]), stamp2)                     # stale -> rejected
    ros.spin_for(0.1)
    send((here[0] + 1, here[1]), stamp, frame='odom')        # wrong frame -> hold
    stamp, here = wait_state(4)
    send(here, stamp)                                        # own cell: explicit hold
    stamp, here = wait_state(5)
    send((here[0] + 1, here[1]), stamp)                      # valid: right
    assert ros.spin_until(lambda: episodes, 20), ros.logs()
    summary = episodes[0]
    x, y = start
    assert summary['trajectory'] == [[[x, y]], [[x, y]], [[x, y + 1]], [[x, y + 1]],
                                     [[x, y + 1]], [[x, y + 1]], [[x + 1, y + 1]]]
    assert summary['rejected'] == [4] and summary['late'] == [1]
    assert summary['holds'] == [4] and summary['collisions'] == [0]
    counters = summary['counters']
    for key in ('goal_not_adjacent', 'goal_future', 'goal_stale', 'goal_malformed'):
        assert counters[key] == 1, counters
    out = sim.output()
    for text in ('not adjacent', 'after the current state', 'before the current state',
                 "goal frame 'odom'"):
        assert text in out, (text, out)
    assert sim.popen.poll() is None


def goal_probe(ros):
    """(episode summaries, state stamps, agent 0's goal publisher), filled as the test spins."""
    from geometry_msgs.msg import PoseStamped
    episodes, stamps = [], []
    ros.node.create_subscription(String, '/sim/episode',
                                 lambda m: episodes.append(json.loads(m.data)), qos.EPISODE)
    ros.node.create_subscription(PoseArray, '/agents/poses',
                                 lambda m: stamps.append(m.header.stamp), qos.STATE)
    return episodes, stamps, ros.node.create_publisher(PoseStamped, '/agent_0/goal_pose',
                                                       qos.STATE)


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_goal_with_huge_or_non_finite_numbers_is_refused_and_the_sim_plays_on(ros, mode):
    """x = 1e19 once ended the sim with an OverflowError; now each is a counted rejection."""
    episodes, stamps, goal = goal_probe(ros)
    dc = ros.node.create_publisher(OccupancyGrid, '/agent_0/dc', qos.LATCHED)
    dc.publish(cv.dc_to_msg(named_dc('entire', SHAPE), INFO))
    sim = ros.start('sim_node', params={'n_agents': 1, 'episodes': 1, 'episode_steps': 8,
                                        'action_timeout': 0.3, 'mode': mode, 'rate_hz': 5.0})
    bad = [('x', 1e19), ('y', -1e19), ('x', float('nan')), ('z', float('inf'))]
    sent = 0
    deadline = time.monotonic() + 30
    while not episodes and time.monotonic() < deadline:
        ros.spin_for(0.05)
        if len(stamps) >= 2 + sent and sent < len(bad):      # one per state, once stepping
            msg = cv.goal_to_msg(tuple(WORLD.start_cells[0]), INFO, stamps[-1])
            setattr(msg.pose.position, *bad[sent])
            goal.publish(msg)
            sent += 1
    assert episodes, ros.logs()
    assert sim.popen.poll() is None, sim.output()
    assert episodes[0]['counters']['goal_malformed'] == len(bad), episodes[0]['counters']
    out = sim.output()
    assert 'outside the' in out and 'non-finite' in out and 'Traceback' not in out


def test_goal_drops_are_counted_and_reported(ros):
    """A goal for an agent outside the team, an old-stamped and a negative-stamped goal each
    get a line and a counter; a repeated answer is a counted duplicate."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped
    episodes, stamps, goal = goal_probe(ros)
    stranger = ros.node.create_publisher(PoseStamped, '/agent_3/goal_pose', qos.STATE)
    sim = ros.start('sim_node', params={'n_agents': 1, 'episodes': 1, 'episode_steps': 6,
                                        'action_timeout': 0.5})
    assert ros.spin_until(lambda: len(stamps) >= 2, 30), sim.output()
    here = tuple(WORLD.start_cells[0])
    first = stamps[0]
    stranger.publish(cv.goal_to_msg(here, INFO, stamps[-1]))
    current = stamps[-1]
    goal.publish(cv.goal_to_msg(here, INFO, current))               # hold: answered
    ros.spin_for(0.1)
    goal.publish(cv.goal_to_msg(here, INFO, current))               # duplicate
    if cv.stamp_to_ns(first) < cv.stamp_to_ns(current):
        goal.publish(cv.goal_to_msg(here, INFO, first))             # stale (older state)
    goal.publish(cv.goal_to_msg(here, INFO, Time(sec=-5)))          # negative stamp: stale
    assert ros.spin_until(lambda: episodes, 30), sim.output()
    counters = episodes[0]['counters']
    assert counters.get('goal_duplicate', 0) >= 1 and counters.get('goal_stale', 0) >= 1
    assert sim.wait_for_output('agent 3 is not in the team', 10), sim.output()
    assert 'before the current state' in sim.output()


def test_policy_that_dies_does_not_stop_the_others(ros):
    episodes, answers = [], []
    ros.node.create_subscription(String, '/sim/episode',
                                 lambda m: episodes.append(json.loads(m.data)), qos.EPISODE)
    # Subscribed before any node starts, so it is matched when the victim's first goals go out.
    ros.node.create_subscription(PoseStamped, '/agent_3/goal_pose', answers.append, qos.STATE)
    # 10 steps/s at most: the victim's first answers come long before the episode could end;
    # 0.5 s for the living ones, so a busy machine's stall does not make them late.
    ros.start('sim_node', params={'episodes': 1, 'episode_steps': 40, 'action_timeout': 0.5,
                                  'max_rate_hz': 10.0})
    ros.start('manager_node', params={'scenario': 'exp2'})
    ros.start('policy_node', extra=['--agents', '0,1,2'])
    victim = ros.start('policy_node', ns='/agent_3')
    # Killed once it has answered a few states ('first state' in its log only says a state
    # arrived; on a busy machine its first decision may come later).
    assert ros.spin_until(lambda: len(answers) >= 3, 40), ros.logs()
    victim.stop(signal.SIGKILL, 5)
    assert ros.spin_until(lambda: episodes, 60), ros.logs()
    summary = episodes[0]
    assert summary['steps'] == 40
    # The living agents are never late because of the death: had it stopped them, they would
    # miss every state after it (about 35). A stall of all four processes in the first second
    # (seen once in five runs here: late [2, 1, 1, 39], the victim's answers came late too) can
    # cost them one or two states before the death, so the bound is 3, not 0.
    assert max(summary['late'][:3]) <= 3, summary['late']
    # The victim missed the states after its death. How many of its few answers before it came
    # within action_timeout depends on the load (once in four CI runs 2 of 3, so 38 late), so
    # the count is bounded only from below; that it answered at all is the wait above.
    assert summary['late'][3] >= 1, summary['late']
    assert sum(summary['objects'][:3]) > 0


def test_unknown_agent_namespace_exits_with_a_message(ros):
    code, out = ros.run('policy_node', ['--ros-args', '-r', '__ns:=/robot_x'], timeout=30)
    assert code == 2 and "namespace '/robot_x' is not agent_<i>" in out, out


def test_agent_outside_the_team_is_reported_and_node_stays_up(ros):
    ros.start('sim_node', params={'episodes': 0, 'n_agents': 2, 'startup_timeout': 0.5})
    stray = ros.start('policy_node', ns='/agent_5')
    assert stray.wait_for_output('agent 5 is not in the team of 2', 30), ros.logs()
    assert stray.popen.poll() is None


@pytest.mark.parametrize('kind', ['missing', 'garbage', 'no_network_for_agent'])
def test_bad_checkpoint_exits_non_zero_naming_the_file(ros, tmp_path, kind):
    path = tmp_path / f'{kind}.pt'
    agent = 0
    if kind == 'garbage':
        path.write_bytes(b'not a checkpoint at all')
    elif kind == 'no_network_for_agent':
        from sfda_ros.core.checkpoint import save_checkpoint
        from sfda_ros.core.config import Config
        from sfda_ros.core.model import build_model
        config = Config.from_dict({'game': {'n_agents': 2, 'map': 'tiny', 'n_objects': 4}})
        net = build_model(config, (9, 7), 4)
        save_checkpoint(path, config, net)
        agent = 3
    code, out = ros.run('policy_node', ['--ros-args', '-r', f'__ns:=/agent_{agent}', '-p',
                                        'policy:=checkpoint', '-p', f'checkpoint:={path}'],
                        timeout=60)
    assert code == 3, out
    assert str(path) in out, out
    problem = {'missing': 'does not exist', 'garbage': 'cannot be read',
               'no_network_for_agent': 'no network for agent 3'}[kind]
    assert problem in out, out


def set_parameter(ros, node_name, name, value):
    client = ros.node.create_client(SetParameters, f'/{node_name}/set_parameters')
    assert client.wait_for_service(timeout_sec=60)
    request = SetParameters.Request()
    typed = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value) \
        if isinstance(value, int) else \
        ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    request.parameters = [ParameterMsg(name=name, value=typed)]
    future = client.call_async(request)
    assert ros.spin_until(future.done, 60)
    return future.result().results[0]


def test_broken_scenario_keeps_the_last_good_assignment(ros, tmp_path):
    broken = tmp_path / 'broken.yaml'
    broken.write_text('name: broken\ncases:\n  - dcs: [entire, half0\n')
    wrong_n = tmp_path / 'three.yaml'
    wrong_n.write_text('cases:\n  - dcs: [entire, half0, half1]\n')
    seen = {}
    for i in range(4):
        ros.node.create_subscription(OccupancyGrid, f'/agent_{i}/dc',
                                     lambda m, i=i: seen.__setitem__(i, m), qos.LATCHED)
    world_map = ros.node.create_publisher(OccupancyGrid, '/map', qos.LATCHED)
    world_map.publish(cv.walls_to_msg(WORLD.walls, INFO))
    manager = ros.start('manager_node', params={'scenario': str(broken)})
    assert manager.wait_for_output('bad_scenario #1', 20), manager.output()
    assert 'not valid YAML' in manager.output()
    assert ros.spin_until(lambda: len(seen) == 4 and all(
        cv.msg_to_grid(seen[i]).min() == 100 for i in range(4)), 10)   # entire meanwhile
    result = set_parameter(ros, 'manager', 'scenario', 'pattern2')
    assert result.successful, result.reason
    want = named_dc('right', SHAPE)
    assert ros.spin_until(lambda: np.array_equal(cv.msg_to_grid(seen[0]) > 0, want), 10)
    for bad, reason in ((broken, 'not valid YAML'), (wrong_n, 'gives 3 DCs for 4 agents'),
                        ('no_such_scenario', 'no scenarios named')):
        result = set_parameter(ros, 'manager', 'scenario', str(bad))
        assert not result.successful and reason in result.reason, result.reason
    ros.spin_for(0.5)
    assert np.array_equal(cv.msg_to_grid(seen[0]) > 0, want)     # last good stays
    assert 'bad_scenario #4' in manager.output()
    assert manager.popen.poll() is None
    # `ros2 param set /manager case 1` sends an integer: an index, as the docs say
    assert set_parameter(ros, 'manager', 'scenario', 'paper_biased').successful
    result = set_parameter(ros, 'manager', 'case', 4)                  # k2_entire0
    assert result.successful, result.reason
    want = named_dc('right', SHAPE)
    assert ros.spin_until(lambda: np.array_equal(cv.msg_to_grid(seen[1]) > 0, want), 10)
    result = set_parameter(ros, 'manager', 'case', 99)
    assert not result.successful and 'cases 0..15' in result.reason, result.reason


@pytest.mark.parametrize('delay', [0.3, 4.0])
def test_sigint_at_any_time_ends_every_node(ros, delay):
    procs = [ros.start('sim_node', params={'episodes': 0, 'max_rate_hz': 40.0}),
             ros.start('manager_node'),
             ros.start('policy_node', extra=['--agents', '0,1,2,3'])]
    time.sleep(delay)
    for proc in procs:
        code = proc.stop(signal.SIGINT, 10)
        if code is None:              # where it is, for the next one to read (launcher)
            proc.stop(DUMP_STACKS, 1.0)
        assert code is not None, f'{proc.label} ignored SIGINT:\n{proc.output()}'
        # 0.3 s: the interpreter may still be starting (killed by the signal: -2), importing
        # (sfda_ros.launcher: 130) or already spinning (0); never a traceback
        early = (0, 130, -signal.SIGINT)
        assert code in ((0,) if delay > 1 else early), (proc.label, code, proc.output())
        assert 'Traceback' not in proc.output(), proc.output()


def run_python(ros, code: str):
    """Run `code` in a fresh interpreter with the test's ROS environment (rc, stdout, stderr)."""
    import subprocess
    import sys
    return subprocess.run([sys.executable, '-c', code], env=ros.env, capture_output=True,
                          text=True, timeout=60)


def test_executor_built_after_a_signal_leaves_no_traceback(ros):
    """Ctrl-C while rclpy builds the executor (seen on Jazzy 0.3 s into start-up): rclpy's
    __init__ fails before it sets `_sigint_gc`, and its __del__ then printed an AttributeError
    traceback at exit. make_executor's executor fails without one; the failure still raises."""
    code = ('import gc, rclpy\n'
            'from sfda_ros.ros.process import make_executor\n'
            'rclpy.init()\n'
            'rclpy.shutdown()\n'
            'try:\n'
            '    make_executor()\n'
            'except Exception as exc:\n'
            '    print("raised", type(exc).__name__)\n'
            'gc.collect()\n'
            'print("clean end")\n')
    done = run_python(ros, code)
    assert 'raised' in done.stdout and 'clean end' in done.stdout, done.stdout + done.stderr
    assert 'Traceback' not in done.stderr, done.stderr


def test_a_sigint_that_rclpy_never_wakes_the_executor_for_still_ends_the_node(ros):
    """The lost wake-up seen once on Jazzy under load (process.spin_until_interrupted): here
    rclpy's own signal handler is uninstalled once the node is built, so a SIGINT neither
    shuts the context down nor wakes the executor, and the node has nothing else to wake it.
    Only the Python handler of note_interrupts sees the signal; main() must still end, cleanly.
    """
    import subprocess
    import sys
    code = ('import rclpy, rclpy.signals\n'
            'from rclpy.node import Node\n'
            'from sfda_ros.ros.process import spin_single_node\n'
            'def build():\n'
            '    node = Node("deaf")\n'
            '    rclpy.signals.uninstall_signal_handlers()\n'
            '    print("built", flush=True)\n'
            '    return node\n'
            'spin_single_node(build, "t")\n'
            'print("clean end", flush=True)\n')
    proc = subprocess.Popen([sys.executable, '-c', code], env=ros.env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'built', proc.stderr.read()
        time.sleep(1.0)                       # well into the executor's wait
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0 and 'clean end' in out, (proc.returncode, out, err)
    assert 'Traceback' not in err, err


def test_node_built_after_a_signal_shut_rclpy_down_ends_cleanly(ros):
    """Ctrl-C between rclpy.init and the node's construction: rclpy's handler shuts the context
    down, the node's constructor raises RCLError; main() ends quietly instead of a traceback.
    Any other failure still propagates."""
    code = ('import rclpy\n'
            'from rclpy.node import Node\n'
            'from sfda_ros.ros.process import spin_single_node\n'
            'def interrupted():\n'
            '    rclpy.shutdown()\n'
            '    return Node("late")\n'
            'def broken():\n'
            '    raise RuntimeError("a real bug")\n'
            'spin_single_node(interrupted, "t")\n'
            'print("clean end")\n'
            'spin_single_node(broken, "t")\n')
    done = run_python(ros, code)
    assert 'clean end' in done.stdout, done.stdout + done.stderr
    assert done.returncode == 1 and 'RuntimeError: a real bug' in done.stderr
    assert done.stderr.count('Traceback') == 1, done.stderr


def test_an_executor_with_hot_nodes_waits_on_them_and_still_serves_the_others(ros, monkeypatch):
    """make_executor(hot_nodes=...) (composed policies, fleet_bridge): between sweeps the wait
    set holds the hot node's entities only; a cold node's subscription, timer and parameter
    service are still served, at the sweeps."""
    import rclpy
    from rclpy.executors import Executor
    from rcl_interfaces.srv import ListParameters
    from std_msgs.msg import String
    from sfda_ros.ros.process import make_executor
    waited_on = []
    original = Executor._wait_for_ready_callbacks

    def spy(self, timeout_sec=None, nodes=None, condition=lambda: False):
        waited_on.append(None if nodes is None else [n.get_name() for n in nodes])
        return original(self, timeout_sec, nodes, condition)
    monkeypatch.setattr(Executor, '_wait_for_ready_callbacks', spy)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros.domain)
    try:
        hot, cold, talker = (rclpy.create_node(name, context=context)
                             for name in ('hot', 'cold', 'talker'))
        executor = make_executor(context, hot_nodes=[hot], sweep_s=0.05)
        for node in (hot, cold, talker):
            executor.add_node(node)
        got = {'hot': 0, 'cold': 0, 'timer': 0}

        def count(key):
            got[key] += 1
        hot.create_subscription(String, '/exec_hot', lambda msg: count('hot'), 10)
        cold.create_subscription(String, '/exec_cold', lambda msg: count('cold'), 10)
        cold.create_timer(0.02, lambda: count('timer'))
        pubs = [talker.create_publisher(String, topic, 10)
                for topic in ('/exec_hot', '/exec_cold')]
        client = talker.create_client(ListParameters, '/cold/list_parameters')
        future = None
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not (
                min(got.values()) >= 3 and future is not None and future.done()):
            for pub in pubs:
                pub.publish(String(data='x'))
            if future is None and client.service_is_ready():
                future = client.call_async(ListParameters.Request())
            executor.spin_once(timeout_sec=0.01)
        assert min(got.values()) >= 3 and future is not None and future.done(), got
        assert 'use_sim_time' in future.result().result.names
        assert None in waited_on and ['hot'] in waited_on, waited_on
        executor.shutdown()
    finally:
        rclpy.try_shutdown(context=context)
