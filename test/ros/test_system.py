"""Real nodes over loopback DDS: re-direction, ADC updates, late joiners, the dc command."""

import time

from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
import numpy as np

from sfda_ros.core.dc import aggregate_adc, load_scenario, named_dc
from sfda_ros.core.world import load_world
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos

SHAPE = load_world('central_room').shape
INFO = cv.make_info(SHAPE)


class Latest:
    """The newest message of some topics, and how many arrived."""

    def __init__(self, ros):
        self.ros = ros
        self.msgs = {}
        self.counts = {}
        self.history = {}

    def watch(self, topic, msg_type, qos_profile, keep=False):
        def store(msg):
            self.msgs[topic] = msg
            self.counts[topic] = self.counts.get(topic, 0) + 1
            if keep:
                self.history.setdefault(topic, []).append(msg)
        self.ros.node.create_subscription(msg_type, topic, store, qos_profile)

    def grid(self, topic):
        return cv.msg_to_grid(self.msgs[topic]) if topic in self.msgs else None


def start_team(ros, scenario='exp2', policy='greedy', steps=200, episodes=0, **sim):
    params = {'episodes': episodes, 'episode_steps': steps, 'action_timeout': 1.0,
              'max_rate_hz': 40.0}   # leave CPU to the test's own processes (2 cores)
    params.update(sim)
    ros.start('sim_node', params=params)
    ros.start('manager_node', params={'scenario': scenario})
    return ros.start('policy_node', extra=['--agents', '0,1,2,3'], params={'policy': policy})


def expected_adcs(names):
    return aggregate_adc(np.stack([named_dc(n, SHAPE) for n in names]))


def test_external_dc_redirects_agent_and_updates_every_adc_within_one_step(ros):
    seen = Latest(ros)
    for i in range(4):
        seen.watch(f'/agent_{i}/adc', OccupancyGrid, qos.LATCHED)
        seen.watch(f'/agent_{i}/dc', OccupancyGrid, qos.LATCHED)
    poses = []
    ros.node.create_subscription(PoseArray, '/agents/poses', poses.append, qos.STATE)
    start_team(ros)
    before = expected_adcs(['entire', 'half0', 'half1', 'half2'])
    assert ros.spin_until(lambda: all(
        seen.grid(f'/agent_{i}/adc') is not None
        and np.array_equal(seen.grid(f'/agent_{i}/adc'), before[i]) for i in range(4))
        and len(poses) > 5, 30), ros.logs()

    # A raw DC (values 1, not the canonical 100), as `ros2 topic pub` would send it.
    upper = named_dc('upper', SHAPE)
    raw = np.where(upper, 1, 0).astype(np.int8)
    pub = ros.node.create_publisher(OccupancyGrid, '/agent_2/dc', qos.LATCHED)
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 4, 10)  # mgr, sim, policy, us
    after = expected_adcs(['entire', 'half0', 'upper', 'half2'])
    states_before = len(poses)
    sent = time.monotonic()
    pub.publish(cv.grid_to_msg(raw, INFO))

    def updated():
        return all(np.array_equal(seen.grid(f'/agent_{i}/adc'), after[i]) for i in range(4))
    assert ros.spin_until(updated, 10), ros.logs()
    latency = time.monotonic() - sent
    states_between = len(poses) - states_before
    # The manager re-latched agent_2's DC in canonical form.
    assert ros.spin_until(lambda: set(np.unique(seen.grid('/agent_2/dc'))) == {0, 100}
                          and np.array_equal(seen.grid('/agent_2/dc') > 0, upper), 5)
    # Every ADC is updated within one step: in lockstep the sim holds the next state until the
    # manager's ADCs match the new DC (at most adc_settle = 1 s), so the step after the change is
    # taken with them; the sim says so when they did not follow. The wall time is printed, not
    # bounded (a loaded machine stretches it; benchmarks/bench_ros.py measures such figures).
    print(f'DC -> all ADCs: {latency * 1e3:.1f} ms, {states_between} states at the probe')
    assert 'did not follow a DC change' not in ros.procs[0].output()
    # The re-directed agent (greedy) moves into its new area and stays there.
    mark = len(poses)
    assert ros.spin_until(lambda: len(poses) >= mark + 80, 60), ros.logs()
    ys = [cv.pose_array_to_positions(p, INFO)[2, 1] for p in poses[mark + 50:mark + 80]]
    assert np.mean(np.array(ys) >= SHAPE[1] // 2) >= 0.8, ys
    assert ros.procs[1].wait_for_output('re-directed by an external DC', 30), ros.logs()


def test_volatile_dc_publisher_works_like_ros2_topic_pub(ros):
    """`ros2 topic pub` publishes volatile by default: a transient-local reader alone would
    never match it, and rclpy would print a DURABILITY warning in every node."""
    seen = Latest(ros)
    seen.watch('/agent_0/adc', OccupancyGrid, qos.LATCHED)
    seen.watch('/agent_1/dc', OccupancyGrid, qos.LATCHED)
    start_team(ros)
    assert ros.spin_until(lambda: '/agent_0/adc' in seen.msgs, 30), ros.logs()
    pub = ros.node.create_publisher(OccupancyGrid, '/agent_1/dc', qos.LIVE)
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 3, 20)  # mgr, sim, policy
    raw = np.where(named_dc('upper', SHAPE), 7, 0).astype(np.int8)
    pub.publish(cv.grid_to_msg(raw, INFO))
    want = expected_adcs(['entire', 'upper', 'half1', 'half2'])[0]
    assert ros.spin_until(lambda: np.array_equal(seen.grid('/agent_0/adc'), want), 10), \
        ros.logs()
    # The manager re-latched it, canonical, for late joiners.
    late = Latest(ros)
    late.watch('/agent_1/dc', OccupancyGrid, qos.LATCHED)
    assert ros.spin_until(lambda: late.grid('/agent_1/dc') is not None and np.array_equal(
        late.grid('/agent_1/dc'), np.where(named_dc('upper', SHAPE), 100, 0)), 10)
    # the manager logs after it has published the new ADCs: on a loaded machine the line may
    # reach its log after the ADCs reach this test
    assert ros.procs[1].wait_for_output('re-directed by an external DC', 30), ros.logs()
    assert ros.procs[1].output().count('re-directed by an external DC') == 1
    # No node warns that the volatile writer is incompatible with its latched reader: the
    # live reader takes its messages, so the mismatch is by design.
    for proc in ros.procs:
        assert 'incompatible qos' not in proc.output().lower(), proc.output()


def test_dc_command_delivers_and_exits_zero(ros):
    seen = Latest(ros)
    start_team(ros)
    seen.watch('/agent_1/adc', OccupancyGrid, qos.LATCHED)
    assert ros.spin_until(lambda: '/agent_1/adc' in seen.msgs, 30), ros.logs()
    code, out = ros.run('dc_cli', ['agent_2', 'lower'], timeout=40)
    assert code == 0, out
    assert 'adopted (re-latched by the manager)' in out
    want = expected_adcs(['entire', 'half0', 'lower', 'half2'])[1]
    assert ros.spin_until(lambda: np.array_equal(seen.grid('/agent_1/adc'), want), 10), (
        out, seen.counts, np.unique(seen.grid('/agent_1/adc'), return_counts=True), ros.logs())
    code, out = ros.run('dc_cli', ['agent_3', '--rect', '0', '0', '10', '5'], timeout=40)
    assert code == 0, out
    want = aggregate_adc(np.stack([named_dc('entire', SHAPE), named_dc('half0', SHAPE),
                                   named_dc('lower', SHAPE),
                                   np.pad(np.ones((11, 6), bool),
                                          ((0, SHAPE[0] - 11), (0, SHAPE[1] - 6)))]))[1]
    assert ros.spin_until(lambda: np.array_equal(seen.grid('/agent_1/adc'), want), 10)
    # A late joiner (a new subscription) gets the manager's latched, canonical DC.
    late = Latest(ros)
    late.watch('/agent_3/dc', OccupancyGrid, qos.LATCHED)
    assert ros.spin_until(lambda: late.grid('/agent_3/dc') is not None
                          and late.grid('/agent_3/dc').sum() == 66 * 100, 10)


def test_dc_command_errors(ros, tmp_path):
    code, out = ros.run('dc_cli', ['agent_2', 'lower', '--timeout', '1'], timeout=30)
    assert code == 1 and 'no /map' in out, out
    start_team(ros)
    seen = Latest(ros)
    seen.watch('/agent_0/adc', OccupancyGrid, qos.LATCHED)
    assert ros.spin_until(lambda: '/agent_0/adc' in seen.msgs, 30), ros.logs()
    code, out = ros.run('dc_cli', ['agent_9', 'lower', '--timeout', '5'], timeout=30)
    assert code == 1 and 'agent_9' in out and 'not part of the team' in out, out
    code, out = ros.run('dc_cli', ['agent_2', 'diagonal', '--timeout', '5'], timeout=30)
    assert code == 2 and 'diagonal' in out, out
    bad = tmp_path / 'small.pgm'
    bad.write_bytes(b'P5 4 4 255\n' + bytes(16))
    code, out = ros.run('dc_cli', ['agent_2', '--image', str(bad), '--timeout', '5'],
                        timeout=30)
    assert code == 2 and '4 x 4' in out, out


def test_image_dc(ros, tmp_path):
    start_team(ros)
    seen = Latest(ros)
    seen.watch('/agent_0/dc', OccupancyGrid, qos.LATCHED)
    assert ros.spin_until(lambda: '/agent_0/dc' in seen.msgs, 30), ros.logs()
    # Dark pixels (top-left 10 x 5 of the image = high y, low x) are in the DC.
    pixels = np.full((SHAPE[1], SHAPE[0]), 255, np.uint8)
    pixels[:5, :10] = 0
    path = tmp_path / 'area.pgm'
    path.write_bytes(f'P5 {SHAPE[0]} {SHAPE[1]} 255\n'.encode() + pixels.tobytes())
    code, out = ros.run('dc_cli', ['agent_0', '--image', str(path)], timeout=40)
    assert code == 0, out
    want = np.zeros(SHAPE, bool)
    want[:10, SHAPE[1] - 5:] = True
    assert ros.spin_until(lambda: np.array_equal(seen.grid('/agent_0/dc') > 0, want), 10)


def test_late_joining_policy_gets_map_dc_adc(ros):
    goals = []
    ros.node.create_subscription(PoseStamped, '/agent_3/goal_pose', goals.append, qos.STATE)
    ros.start('sim_node', params={'episodes': 0, 'episode_steps': 200, 'action_timeout': 0.2,
                                  'startup_timeout': 1.0, 'max_rate_hz': 40.0})
    ros.start('manager_node', params={'scenario': 'exp2'})
    ros.start('policy_node', extra=['--agents', '0,1,2'], params={'policy': 'adc_greedy'})
    sim = ros.procs[0]
    assert sim.wait_for_output('agent_3 sent no goal', 30), ros.logs()
    late = ros.start('policy_node', ns='/agent_3', params={'policy': 'adc_greedy'})
    assert ros.spin_until(lambda: len(goals) >= 10, 40), ros.logs()
    out = late.output()
    assert '/map 49 x 25 received' in out
    assert 'no DC' not in out and 'no ADC' not in out, out
    # The probe, a late joiner too, gets every latched grid at once.
    seen = Latest(ros)
    for topic in ('/map', '/agent_3/dc', '/agent_3/adc'):
        seen.watch(topic, OccupancyGrid, qos.LATCHED)
    assert ros.spin_until(lambda: len(seen.msgs) == 3, 10)
    dcs = load_scenario('exp2', SHAPE, 4).cases[0].dcs
    np.testing.assert_array_equal(seen.grid('/agent_3/dc') > 0, dcs[3])
    np.testing.assert_array_equal(seen.grid('/agent_3/adc'), aggregate_adc(dcs)[3])
    np.testing.assert_array_equal(cv.msg_to_walls(seen.msgs['/map']),
                                  load_world('central_room').walls)


def test_policy_without_dc_uses_entire_and_says_so_once(ros):
    goals = []
    ros.node.create_subscription(PoseStamped, '/agent_0/goal_pose', goals.append, qos.STATE)
    ros.start('sim_node', params={'episodes': 0, 'n_agents': 1, 'startup_timeout': 0.5,
                                  'action_timeout': 1.0})
    policy = ros.start('policy_node', ns='/agent_0',
                       params={'policy': 'greedy', 'dc_wait': 0.5})
    assert ros.spin_until(lambda: len(goals) >= 20, 40), ros.logs()
    assert policy.output().count('no DC on /agent_0/dc yet: using the entire map') == 1


def raw_grid(shape, fill=100):
    info = cv.make_info(shape)
    return cv.grid_to_msg(np.full(shape, fill, np.int8), info)


def test_typed_episode_summary_matches_the_json(ros):
    import json
    from std_msgs.msg import String
    from sfda_ros.msg import EpisodeSummary
    typed, raw = [], []
    ros.node.create_subscription(EpisodeSummary, '/sim/summary', typed.append, qos.SUMMARY)
    ros.node.create_subscription(String, '/sim/episode', lambda m: raw.append(json.loads(m.data)),
                                 qos.EPISODE)
    start_team(ros, steps=30, episodes=1)
    assert ros.spin_until(lambda: typed and raw, 60), ros.logs()
    msg, summary = typed[0], raw[0]
    assert (msg.episode, msg.steps, msg.map) == (summary['episode'], 30, 'central_room')
    assert msg.objects == summary['objects_total'] and len(msg.agents) == 4
    assert [a.objects for a in msg.agents] == summary['objects']
    assert [a.objects_in_dc for a in msg.agents] == summary['objects_in_dc']
    assert abs(msg.reward - summary['reward_total']) < 1e-9
    assert cv.stamp_to_ns(msg.stamp) == summary['next_episode_stamp_ns']


def test_a_late_summary_reader_gets_the_latest_episode_first(ros):
    """`ros2 topic echo --once /sim/summary` after three episodes prints the third; the JSON
    topic keeps the history for readers that want every episode."""
    from std_msgs.msg import String
    from sfda_ros.msg import EpisodeSummary
    raw = []
    ros.node.create_subscription(String, '/sim/episode', raw.append, qos.EPISODE)
    start_team(ros, steps=10, episodes=3)
    assert ros.spin_until(lambda: len(raw) == 3, 90), ros.logs()
    late, history = [], []
    ros.node.create_subscription(EpisodeSummary, '/sim/summary', late.append, qos.SUMMARY)
    ros.node.create_subscription(String, '/sim/episode', history.append, qos.EPISODE)
    assert ros.spin_until(lambda: late and len(history) == 3, 30), ros.logs()
    import json
    assert [m.episode for m in late] == [json.loads(raw[-1].data)['episode']]
    assert len({json.loads(m.data)['episode'] for m in history}) == 3
