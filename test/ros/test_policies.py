"""Checkpoint-driven policy nodes, sfDA6 vs sfDA7 inputs, realtime mode, runtime scenarios."""

import json

from geometry_msgs.msg import PoseArray
from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
from std_msgs.msg import String

from sfda_ros.core.brains import checkpoint_brain
from sfda_ros.core.checkpoint import save_checkpoint
from sfda_ros.core.config import Config
from sfda_ros.core.dc import aggregate_adc, load_scenario, named_dc
from sfda_ros.core.dc_guard import guard_areas
from sfda_ros.core.model import build_model
from sfda_ros.core.world import load_world
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos

WORLD = load_world('central_room')
SHAPE = WORLD.shape


def write_checkpoint(path, kind='sfda7', n_agents=4, map_name='central_room', shape=SHAPE,
                     n_objects=80):
    config = Config.from_dict({'game': {'n_agents': n_agents, 'map': map_name,
                                        'n_objects': n_objects},
                               'model': {'kind': kind}})
    net = build_model(config, shape, n_agents + 2)
    save_checkpoint(path, config, net)
    return path


def episodes_of(ros):
    out = []
    ros.node.create_subscription(String, '/sim/episode', lambda m: out.append(json.loads(m.data)),
                                 qos.EPISODE)
    return out


def test_checkpoint_drives_an_episode(ros, tmp_path):
    path = write_checkpoint(tmp_path / 'sfda7.pt')
    episodes = episodes_of(ros)
    ros.start('sim_node', params={'episodes': 1, 'episode_steps': 40, 'action_timeout': 2.0})
    ros.start('manager_node', params={'scenario': 'exp2'})
    ros.start('policy_node', extra=['--agents', '0,1,2,3'],
              params={'policy': 'checkpoint', 'checkpoint': str(path)})
    assert ros.spin_until(lambda: episodes, 90), ros.logs()
    summary = episodes[0]
    assert summary['steps'] == 40
    assert summary['late'] == [0] * 4 and summary['rejected'] == [0] * 4, summary


def test_checkpoint_for_another_map_exits_after_map(ros, tmp_path):
    path = write_checkpoint(tmp_path / 'tiny.pt', n_agents=4, map_name='tiny', shape=(9, 7),
                            n_objects=4)
    world_map = ros.node.create_publisher(OccupancyGrid, '/map', qos.LATCHED)
    world_map.publish(cv.walls_to_msg(WORLD.walls, cv.make_info(SHAPE)))
    proc = ros.start('policy_node', ns='/agent_0',
                     params={'policy': 'checkpoint', 'checkpoint': str(path)})
    assert ros.spin_until(lambda: proc.popen.poll() is not None, 40), proc.output()
    assert proc.popen.returncode == 3
    out = proc.output()
    assert str(path) in out and '(9, 7) map' in out and '(49, 25)' in out, out


def test_realtime_mode_steps_at_rate_hz(ros):
    episodes = episodes_of(ros)
    ros.start('sim_node', params={'episodes': 2, 'episode_steps': 30, 'mode': 'realtime',
                                  'rate_hz': 10.0})
    ros.start('manager_node', params={'scenario': 'exp2'})
    ros.start('policy_node', extra=['--agents', '0,1,2,3'])
    assert ros.spin_until(lambda: len(episodes) >= 2, 60), ros.logs()
    # The sim does not wait: while the policies start (discovery, latched DCs) the first
    # ticks find no goal (late) or an answer to an older state (stale, rejected). The second
    # episode runs on answers that arrive between two ticks; how many of its 120 decisions
    # miss their 0.1 s depends on the machine's load (bench_ros measures latency), so only
    # "not all of them" is asserted here.
    summary = episodes[1]
    assert summary['steps'] == 30, summary
    assert sum(summary['late']) + sum(summary['rejected']) < 4 * 30, summary
    assert sum(summary['objects']) > 0


@pytest.mark.parametrize('scenario,extra,expect', [
    ('random', {}, ["case 'random'"] * 6),
    ('paper_biased', {'cycle_cases': True},
     [f"case '{c}'" for c in ('k1_entire0', 'k1_entire1', 'k1_entire2', 'k1_entire3',
                              'k2_entire0', 'k2_entire1')]),
])
def test_manager_redraws_or_cycles_cases_every_episode(ros, scenario, extra, expect):
    episodes = episodes_of(ros)
    ros.start('sim_node', params={'episodes': 6, 'episode_steps': 10})
    manager = ros.start('manager_node', params={'scenario': scenario, 'seed': 3, **extra})
    ros.start('policy_node', extra=['--agents', '0,1,2,3'])
    assert ros.spin_until(lambda: len(episodes) >= 6, 60), ros.logs()
    assert manager.wait_for_output(expect[-1], 5), manager.output()
    out = manager.output()
    positions = [out.index(text, out.index(expect[0])) for text in expect[1:]]
    assert positions == sorted(positions), out


@pytest.mark.parametrize('episode_dcs', [True, False])
def test_new_episode_waits_for_the_new_random_draw(ros, episode_dcs):
    """episode_dcs: state 0 of every episode waits for the manager's new DCs, so no DC changes
    while an episode steps; without it the draw lands in the first steps (counted)."""
    episodes = episodes_of(ros)
    ros.start('sim_node', params={'episodes': 5, 'episode_steps': 10,
                                  'episode_dcs': episode_dcs})
    ros.start('manager_node', params={'scenario': 'random', 'seed': 3})
    ros.start('policy_node', extra=['--agents', '0,1,2,3'])
    assert ros.spin_until(lambda: len(episodes) >= 5, 60), ros.logs()
    changes = [e['dc_changes'] for e in episodes]
    if episode_dcs:
        assert all(c == [0] * 4 for c in changes), changes
        assert 'episode_dc_timeout' not in episodes[-1]['counters'], episodes[-1]
    else:
        assert sum(map(sum, changes[1:])) > 0, changes


def test_checkpoint_for_another_team_size_exits(ros, tmp_path):
    path = write_checkpoint(tmp_path / 'two.pt', n_agents=2)
    ros.start('sim_node', params={'episodes': 0, 'n_agents': 4, 'startup_timeout': 0.5})
    proc = ros.start('policy_node', ns='/agent_0',
                     params={'policy': 'checkpoint', 'checkpoint': str(path)})
    assert ros.spin_until(lambda: proc.popen.poll() is not None, 40), proc.output()
    assert proc.popen.returncode == 3
    assert str(path) in proc.output() and 'trained for 2 agents' in proc.output()


def test_policy_inputs_equal_the_core_observation(tmp_path):
    """What a policy node feeds its network is exactly the core's observation of that agent."""
    from sfda_ros.core.config import GameConfig
    from sfda_ros.core.dc import load_scenario
    from sfda_ros.core.game import Game
    path = str(write_checkpoint(tmp_path / 'sfda7.pt'))
    game = Game(WORLD, GameConfig(), 1, 4)
    game.reset(load_scenario('exp2', SHAPE, 4).cases[0].dcs[None])
    for _ in range(15):
        game.step(np.random.default_rng(0).integers(4, size=(1, 4)))
    obs = game.observe()
    info = cv.make_info(SHAPE)
    # Through the messages, as the node gets them.
    walls = cv.msg_to_walls(cv.walls_to_msg(WORLD.walls, info))
    objects = cv.msg_to_objects(cv.objects_to_msg(game.objects[0], info), info)
    positions = cv.pose_array_to_positions(cv.positions_to_pose_array(game.positions[0], info),
                                           info)
    for i in range(4):
        brain = checkpoint_brain(path, i, SHAPE, 0, 'cpu')
        dc_in = cv.msg_to_dc(cv.dc_to_msg(game.dcs[0, i], info), info)
        adc_in = cv.msg_to_adc(cv.adc_to_msg(game.adcs[0, i], info), info)
        view, position, dc, adc, _memory, _walls = brain.inputs(i, walls, objects, positions,
                                                                dc_in, adc_in)
        np.testing.assert_array_equal(view[0, 0], obs.local_view[0, i])
        np.testing.assert_array_equal(position[0, 0], obs.positions[0, i])
        np.testing.assert_array_equal(dc[0, 0], obs.dc[0, i])
        np.testing.assert_array_equal(adc[0, 0], obs.adc[0, i])


def test_scheduled_dcs_change_during_every_episode(ros, tmp_path):
    """A case with a schedule: agents 1-3 switch at step 10 of every episode, and every episode
    starts again with the first assignment (sim episode_dcs)."""
    scenario = tmp_path / 'switch.yaml'
    scenario.write_text('cases:\n  - name: switch\n    dcs: [entire, half2, half2, half2]\n'
                        '    schedule:\n      - {step: 10, dcs: [entire, half0, half0, half0]}\n')
    episodes = episodes_of(ros)
    # Paced at 20 steps/s: the change lands within 2 steps of its step while the manager
    # reacts to /clock within 100 ms (unpaced, a loaded machine can make it later: docs/ROS.md).
    ros.start('sim_node', params={'episodes': 3, 'episode_steps': 30, 'episode_dcs': True,
                                  'max_rate_hz': 20.0})
    manager = ros.start('manager_node', params={'scenario': str(scenario)})
    ros.start('policy_node', extra=['--agents', '0,1,2,3'])
    assert ros.spin_until(lambda: len(episodes) >= 3, 60), ros.logs()
    for summary in episodes:
        assert summary['dc_changes'] == [0, 1, 1, 1], summary
        # published when state 9 is out; in force for the step 9 -> 10 (or a step later)
        assert sorted(a for a, _ in summary['dc_change_steps']) == [1, 2, 3]
        assert all(9 <= t <= 11 for _, t in summary['dc_change_steps']), summary
    assert manager.output().count("case 'switch' from step 10") >= 3, manager.output()
    assert 'step_period' not in manager.output()


def test_manager_step_period_unlike_the_sims_is_reported(ros, tmp_path):
    scenario = tmp_path / 'switch.yaml'
    scenario.write_text('cases:\n  - dcs: [entire, half2, half2, half2]\n'
                        '    schedule: [{step: 5, dcs: [entire, half0, half0, half0]}]\n')
    episodes = episodes_of(ros)
    ros.start('sim_node', params={'episodes': 3, 'episode_steps': 10, 'episode_dcs': True})
    manager = ros.start('manager_node', params={'scenario': str(scenario), 'step_period': 0.2})
    ros.start('policy_node', extra=['--agents', '0,1,2,3'])
    assert ros.spin_until(lambda: len(episodes) >= 3, 60), ros.logs()
    assert manager.wait_for_output("parameter step_period 0.2 s does not match the sim's "
                                   '(0.1 s per step)', 5), manager.output()


def test_policy_follows_a_restarted_sim_and_is_not_wedged_by_a_foreign_future_state(ros):
    """Each sim run (the map_load_time in its /objects: when it started) is followed on its
    own: a restart (stamps from 0 again) is followed, and one foreign state stamped far in the
    future does not silence the run."""
    from geometry_msgs.msg import PoseArray, PoseStamped
    info = cv.make_info(SHAPE)
    goals = []
    ros.node.create_subscription(PoseStamped, '/agent_0/goal_pose',
                                 lambda m: goals.append(cv.stamp_to_ns(m.header.stamp)),
                                 qos.STATE)
    world_map = ros.node.create_publisher(OccupancyGrid, '/map', qos.LATCHED)
    world_map.publish(cv.walls_to_msg(WORLD.walls, info))
    dc = ros.node.create_publisher(OccupancyGrid, '/agent_0/dc', qos.LATCHED)
    dc.publish(cv.dc_to_msg(named_dc('entire', SHAPE), info))
    runs = {name: (ros.node.create_publisher(OccupancyGrid, '/objects', qos.STATE),
                   ros.node.create_publisher(PoseArray, '/agents/poses', qos.STATE),
                   cv.make_info(SHAPE, load_time_ns=started * 10 ** 9))
            for started, name in enumerate(('first', 'restarted', 'foreign'), 1)}
    policy = ros.start('policy_node', ns='/agent_0', params={'policy': 'greedy'})
    assert policy.wait_for_output('received', 30), policy.output()     # /map
    objects = np.zeros(SHAPE, bool)
    objects[30, 5] = True

    def state(run, seconds):
        stamp = cv.ns_to_stamp(int(seconds * 1e9))
        ns = cv.stamp_to_ns(stamp)
        pub_objects, pub_poses, run_info = runs[run]
        assert ros.spin_until(lambda: pub_poses.get_subscription_count() > 0 and
                              pub_objects.get_subscription_count() > 0, 20), policy.output()
        pub_objects.publish(cv.objects_to_msg(objects, run_info, stamp))
        pub_poses.publish(cv.positions_to_pose_array(WORLD.start_cells[:4], info, stamp))
        return ros.spin_until(lambda: ns in goals, 10)

    assert state('first', 50.0) and state('first', 50.1)
    assert state('restarted', 0.0), policy.output()              # a new run from 0 s
    assert state('restarted', 0.1)
    assert state('foreign', 1e6)                                  # one state far ahead
    assert state('restarted', 0.2), policy.output()              # the run goes on
    assert state('restarted', 0.3)
    assert not state('restarted', 0.15)                            # stale in its own run
    assert 'stale_state #1' in policy.output()
    assert 'states from a new sim run' in policy.output()


def test_a_bare_policy_node_drives_with_the_shipped_policy(ros):
    from sfda_ros.core.checkpoint import shipped_policy
    path = shipped_policy()
    assert path.endswith('sfda7_teacher.pt')
    policy = ros.start('policy_node', ns='/agent_1', bare=True)
    assert policy.wait_for_output(f'policy checkpoint ({path})', 60), policy.output()
    assert policy.popen.poll() is None


def test_one_shot_timer_fires_once_and_cancels_quietly(ros):
    """TeamBatch's flush timer: its callback cancels it again (TeamBatch.decide does), and a
    cancelled one never fires."""
    from sfda_ros.ros.process import one_shot_timer
    fired = []
    cancels = []

    def callback():
        fired.append(1)
        cancels[0]()                          # cancelling from inside is a no-op
    cancels.append(one_shot_timer(ros.node, 0.01, callback))
    never = one_shot_timer(ros.node, 0.01, lambda: fired.append('cancelled one'))
    never()
    ros.spin_for(0.3)
    assert fired == [1]
    cancels[0]()
    never()


@pytest.mark.parametrize('scenario, policy', [
    ('quadrants', 'untrained_sfda7'),
    # the gap guard reads the ADC although the sfDA6 network does not
    ('three_quadrants', 'untrained_sfda6'),
])
def test_area_guards_keep_every_agent_in_its_area(ros, scenario, policy):
    """The node's defaults (dc_guard and gap_guard on): untrained networks wander, the guarded
    agents go to their quadrant (the free agent: to the open one) and never leave."""
    from sfda_ros.core.guards import NODE_EXECUTION
    assert NODE_EXECUTION.dc_guard and NODE_EXECUTION.gap_guard
    episodes = episodes_of(ros)
    ros.start('sim_node', params={'episodes': 1, 'episode_steps': 60,
                                  'record_trajectory': True})
    ros.start('manager_node', params={'scenario': scenario})
    ros.start('policy_node', extra=['--agents', '0,1,2,3'], params={'policy': policy})
    assert ros.spin_until(lambda: episodes, 90), ros.logs()
    trajectory = np.array(episodes[0]['trajectory'])                  # (H + 1, N, 2)
    dcs = load_scenario(scenario, SHAPE, 4).cases[0].dcs
    areas = guard_areas(dcs, aggregate_adc(dcs), WORLD.walls, gap_guard=True)
    assert not areas.all(axis=(1, 2)).any()                 # every agent is held somewhere
    for i in range(4):
        inside = areas[i][trajectory[:, i, 0], trajectory[:, i, 1]]
        first = int(np.argmax(inside))
        assert inside.any() and inside[first:].all(), (i, inside.astype(int).tolist())


def set_guards(ros, node, **values):
    """SetParameters on `node`, as `ros2 param set` does; returns the results."""
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    client = ros.node.create_client(SetParameters, f'/{node}/set_parameters')
    assert client.wait_for_service(timeout_sec=60)
    request = SetParameters.Request()
    request.parameters = [
        ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_BOOL,
                                                     bool_value=value)) if isinstance(value, bool)
        else ParameterMsg(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_INTEGER, integer_value=value))
        for name, value in values.items()]
    future = client.call_async(request)
    assert ros.spin_until(future.done, 60)
    return future.result().results


def test_guards_switched_live_apply_from_the_next_decision(ros):
    """dc_guard and gap_guard off at start-up, switched on through SetParameters while the team
    plays: before, the untrained networks leave their quadrants; in the first episode that
    starts after the switch, every agent goes to its quadrant and never leaves. A loop_memory
    below -1 is refused and changes nothing; -1, the default, is 8 for these memoryless
    networks."""
    episodes = episodes_of(ros)
    ros.start('sim_node', params={'episodes': 0, 'episode_steps': 60, 'max_rate_hz': 40.0,
                                  'record_trajectory': True})
    ros.start('manager_node', params={'scenario': 'quadrants'})
    policies = ros.start('policy_node', extra=['--agents', '0,1,2,3'],
                         params={'policy': 'untrained_sfda7', 'dc_guard': False,
                                 'gap_guard': False})
    assert ros.spin_until(lambda: episodes, 90), ros.logs()
    dcs = load_scenario('quadrants', SHAPE, 4).cases[0].dcs
    areas = guard_areas(dcs, aggregate_adc(dcs), WORLD.walls, gap_guard=True)

    def stays_inside(episode, i):
        trajectory = np.array(episode['trajectory'])                 # (H + 1, N, 2)
        inside = areas[i][trajectory[:, i, 0], trajectory[:, i, 1]]
        return bool(inside.any() and inside[int(np.argmax(inside)):].all())
    assert not all(stays_inside(episodes[0], i) for i in range(4))   # unguarded: they wander
    refused = set_guards(ros, 'agent_0/policy', loop_memory=-2)
    assert not refused[0].successful and 'loop_memory' in refused[0].reason
    for i in range(4):
        results = set_guards(ros, f'agent_{i}/policy', dc_guard=True, gap_guard=True)
        assert all(r.successful for r in results), [r.reason for r in results]
    switched = len(episodes)           # episodes[switched] may have begun before the switch
    assert ros.spin_until(lambda: len(episodes) >= switched + 2, 120), ros.logs()
    assert all(stays_inside(episodes[switched + 1], i) for i in range(4))
    assert policies.wait_for_output('guards now loop_guard True, loop_memory 8, dc_guard True')


def test_publish_saliency_gives_a_map_per_stream_stamped_like_the_goal(ros):
    """publish_saliency:=true: after each decision /agent_i/saliency/<stream> (position, dc,
    adc for sfDA7), 0-100 with 100 on the most attended patch, stamped like the goal."""
    from geometry_msgs.msg import PoseStamped
    streams = ('position', 'dc', 'adc')
    maps = {s: [] for s in streams}
    goals = []
    for s in streams:
        ros.node.create_subscription(OccupancyGrid, f'/agent_1/saliency/{s}', maps[s].append,
                                     qos.STATE)
    ros.node.create_subscription(PoseStamped, '/agent_1/goal_pose', goals.append, qos.STATE)
    # episodes 0: states until the maps came (the saliency publishers appear with the first
    # decision, so this reader misses the first few while it discovers them)
    ros.start('sim_node', params={'episodes': 0, 'episode_steps': 15, 'max_rate_hz': 20.0})
    ros.start('manager_node')
    ros.start('policy_node', extra=['--agents', '0,1,2,3'],
              params={'policy': 'untrained_sfda7', 'publish_saliency': True})
    # this reader may also match the goal writer a decision or two after the saliency ones
    # (CI on Jazzy: the first map 1.0 s, the first goal 1.1 s): compare where both arrived
    stamp = lambda msg: cv.stamp_to_ns(msg.header.stamp)  # noqa: E731

    def paired():
        goal_stamps = {stamp(g) for g in goals}
        return all(sum(stamp(m) in goal_stamps for m in maps[s]) >= 3 for s in streams)
    assert ros.spin_until(paired, 90), ros.logs()
    goal_stamps = {stamp(g) for g in goals}
    first, last = min(goal_stamps), max(goal_stamps)
    for s in streams:
        both = [m for m in maps[s] if first <= stamp(m) <= last]
        assert all(stamp(m) in goal_stamps for m in both), s
        grid = cv.msg_to_grid(both[0])
        assert grid.shape == SHAPE and grid.min() >= 0 and grid.max() == 100, s


def test_composed_policies_answer_only_the_asked_agents_and_wait_for_a_late_request(ros):
    """/fleet/asking and a state travel on different topics, which DDS does not order with
    each other: a state that comes before its request waits for it; then only the agents it
    asks answer, whichever came first. The poses are read from their bytes (ros/cdr.py)."""
    from geometry_msgs.msg import PoseStamped
    from sfda_ros.msg import DecisionRequest
    node = ros.node
    info = cv.make_info(SHAPE)
    node.create_publisher(OccupancyGrid, '/map', qos.LATCHED).publish(
        cv.walls_to_msg(WORLD.walls, info))
    dcs = [node.create_publisher(OccupancyGrid, f'/agent_{k}/dc', qos.LATCHED)
           for k in range(3)]
    for pub in dcs:
        pub.publish(cv.dc_to_msg(np.ones(SHAPE, bool), info))
    answers = []
    for k in range(3):
        node.create_subscription(
            PoseStamped, f'/agent_{k}/goal_pose',
            lambda msg, k=k: answers.append((k, cv.stamp_to_ns(msg.header.stamp))), qos.STATE)
    asking = node.create_publisher(DecisionRequest, cv.ASKING_TOPIC, qos.REQUESTS)
    objects = node.create_publisher(OccupancyGrid, '/objects', qos.STATE)
    poses = node.create_publisher(PoseArray, '/agents/poses', qos.STATE)
    policies = ros.start('policy_node', extra=['--agents', '0,1,2'], params={'policy': 'greedy'})
    assert ros.spin_until(lambda: all(p.get_subscription_count() for p in
                                      (asking, objects, poses, *dcs)), 30), policies.output()
    assert ros.spin_until(lambda: policies.output().count('/map 49 x 25 received') == 3,
                          20), policies.output()         # every node has its map
    run_info = cv.copy_info(info)
    positions = WORLD.start_cells[:3]

    def state(stamp_ns):
        stamp = cv.ns_to_stamp(stamp_ns)
        objects.publish(cv.objects_to_msg(np.zeros(SHAPE, bool), run_info, stamp))
        poses.publish(cv.positions_to_pose_array(positions, info, stamp))

    # requests come from now on, as from the bridge (one before every state; here also an
    # empty one every 0.2 s, so they keep coming however slowly the test runs)
    node.create_timer(0.2, lambda: asking.publish(cv.decision_request_msg(1, [])))
    asking.publish(cv.decision_request_msg(1_000, [0, 1, 2]))
    state(1_000)
    assert ros.spin_until(lambda: len(answers) == 3, 30), (answers, policies.output())
    state(2_000)                                 # before its request: held, nobody answers
    ros.spin_for(0.5)
    assert len(answers) == 3, answers
    asking.publish(cv.decision_request_msg(2_000, [1]))
    assert ros.spin_until(lambda: (1, 2_000) in answers, 20), (answers, policies.output())
    asking.publish(cv.decision_request_msg(3_000, [0, 2]))         # the request first
    state(3_000)
    assert ros.spin_until(lambda: {(0, 3_000), (2, 3_000)} <= set(answers), 20), answers
    ros.spin_for(0.3)
    assert sorted(answers[3:]) == [(0, 3_000), (1, 2_000), (2, 3_000)], answers


@pytest.mark.parametrize('agents', ['0', '0,1,2,3'])
def test_a_network_policy_asked_by_the_bridge_leaves_the_reserved_cells(ros, tmp_path, agents):
    """fleet_bridge's request names the driving robots' goals. A network policy (standalone,
    and composed: TeamBatch) asked with every free neighbour but one reserved answers with
    that one, three states in a row, each leaving another open (an untrained network: its
    first choice is anywhere)."""
    from geometry_msgs.msg import PoseStamped
    from sfda_ros.core.game import ACTION_DELTAS
    from sfda_ros.msg import DecisionRequest
    path = write_checkpoint(tmp_path / 'sfda7.pt')
    node = ros.node
    info = cv.make_info(SHAPE)
    node.create_publisher(OccupancyGrid, '/map', qos.LATCHED).publish(
        cv.walls_to_msg(WORLD.walls, info))
    dc = node.create_publisher(OccupancyGrid, '/agent_0/dc', qos.LATCHED)
    dc.publish(cv.dc_to_msg(np.ones(SHAPE, bool), info))
    goals = {}
    node.create_subscription(
        PoseStamped, '/agent_0/goal_pose',
        lambda msg: goals.__setitem__(cv.stamp_to_ns(msg.header.stamp),
                                      cv.goal_to_cell(msg, info)), qos.STATE)
    asking = node.create_publisher(DecisionRequest, cv.ASKING_TOPIC, qos.REQUESTS)
    objects = node.create_publisher(OccupancyGrid, '/objects', qos.STATE)
    poses = node.create_publisher(PoseArray, '/agents/poses', qos.STATE)
    policy = ros.start('policy_node', extra=['--agents', agents],
                       params={'policy': 'checkpoint', 'checkpoint': str(path)})
    assert ros.spin_until(lambda: all(p.get_subscription_count() for p in
                                      (asking, objects, poses, dc)), 30), policy.output()
    assert ros.spin_until(lambda: policy.output().count('/map 49 x 25 received') ==
                          len(agents.split(',')), 30), policy.output()
    positions = WORLD.start_cells[:4]
    neighbours = [tuple(int(v) for v in positions[0] + d) for d in ACTION_DELTAS]
    assert not any(WORLD.walls[c] for c in neighbours)
    for k, open_cell in enumerate(neighbours[:3]):
        stamp_ns = (k + 1) * 1_000
        asking.publish(cv.decision_request_msg(stamp_ns, [0],
                                               [c for c in neighbours if c != open_cell]))
        stamp = cv.ns_to_stamp(stamp_ns)
        objects.publish(cv.objects_to_msg(np.zeros(SHAPE, bool), info, stamp))
        poses.publish(cv.positions_to_pose_array(positions, info, stamp))
        assert ros.spin_until(lambda: stamp_ns in goals, 30), (goals, policy.output())
        assert goals[stamp_ns] == open_cell, (k, goals, policy.output())
