"""A full lockstep run through ROS equals the core game for the same seed and policy."""

import json

import numpy as np
import pytest
from std_msgs.msg import String

from sfda_ros.core.baselines import make_scripted_policy
from sfda_ros.core.config import GameConfig
from sfda_ros.core.dc import load_scenario
from sfda_ros.core.game import Game
from sfda_ros.core.world import load_world
from sfda_ros.ros import qos

STEPS = 60
EPISODES = 2
SEED = 11
POLICY_SEED = 5


def core_reference(scenario, policy_name, n_agents=4):
    world = load_world('central_room')
    game = Game(world, GameConfig(n_agents=n_agents, episode_steps=STEPS), 1, SEED)
    dcs = load_scenario(scenario, world.shape, n_agents).cases[0].dcs
    policy = make_scripted_policy(policy_name, POLICY_SEED)
    episodes = []
    for _ in range(EPISODES):
        game.reset(dcs[None])
        policy.reset()
        reward = np.zeros(n_agents)
        objects = np.zeros(n_agents, int)
        trajectory = [game.positions[0].tolist()]
        actions_seen = []
        while not game.done:
            actions = policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
            result = game.step(actions)
            reward += result.rewards[0]
            objects += result.collected[0]
            trajectory.append(result.positions[0].tolist())
            actions_seen.append(actions[0].tolist())
        episodes.append({'reward': reward.tolist(), 'objects': objects.tolist(),
                         'trajectory': trajectory, 'actions': actions_seen})
    return episodes


def collect_episodes(ros, count, timeout=60.0):
    episodes = []
    ros.node.create_subscription(String, '/sim/episode',
                                 lambda m: episodes.append(json.loads(m.data)), qos.EPISODE)
    ok = ros.spin_until(lambda: len(episodes) >= count, timeout)
    assert ok, f'{len(episodes)} of {count} episodes arrived\n{ros.logs()}'
    return episodes


def test_lockstep_equals_core_game_separate_processes(ros):
    """sim, manager and 4 policy processes (greedy, one seed) replay the core rollout."""
    collect = []
    ros.node.create_subscription(String, '/sim/episode',
                                 lambda m: collect.append(json.loads(m.data)), qos.EPISODE)
    ros.start('sim_node', params={'seed': SEED, 'episodes': EPISODES, 'episode_steps': STEPS,
                                  'record_trajectory': True, 'action_timeout': 5.0,
                                  'record_latency': True})
    ros.start('manager_node', params={'scenario': 'exp2'})
    for i in range(4):
        ros.start('policy_node', ns=f'/agent_{i}', params={'policy': 'greedy',
                                                           'seed': POLICY_SEED})
    assert ros.spin_until(lambda: len(collect) >= EPISODES, 90), ros.logs()
    expected = core_reference('exp2', 'greedy')
    for got, want in zip(collect, expected):
        assert got['late'] == [0] * 4 and got['rejected'] == [0] * 4, got
        assert got['actions'] == want['actions']
        assert got['trajectory'] == want['trajectory']
        assert got['objects'] == want['objects']
        assert got['reward'] == want['reward']
        assert got['steps'] == STEPS
        # every goal was timed by the sim, state published -> goal received
        latency = got['latency_ms']
        assert [len(agent) for agent in latency] == [STEPS] * 4
        assert all(0 < v < 5000 for agent in latency for v in agent)
        assert got['decision_latency_ms']['count'] == 4 * STEPS
        assert got['decision_latency_ms']['max'] == max(max(agent) for agent in latency)
        assert 0 < got['wall_s']


@pytest.mark.parametrize('policy', ['adc_greedy', 'local_adc_greedy', 'local_adc_scout',
                                    'local_adc_team_scout'])
def test_lockstep_equals_core_game_composed(ros, policy):
    """The same with the 4 policies composed in one process on paper_biased: the full-state
    adc_greedy, and local_adc_greedy, local_adc_scout and local_adc_team_scout, whose memory
    each node keeps for its own agent (and starts afresh when its agent is put back on its
    start cell; the team scout's from its own ADC and the state's positions)."""
    collect = []
    ros.node.create_subscription(String, '/sim/episode',
                                 lambda m: collect.append(json.loads(m.data)), qos.EPISODE)
    ros.start('sim_node', params={'seed': SEED, 'episodes': EPISODES, 'episode_steps': STEPS,
                                  'record_trajectory': True, 'action_timeout': 5.0})
    ros.start('manager_node', params={'scenario': 'paper_biased', 'case': 'k1_entire0'})
    ros.start('policy_node', extra=['--agents', '0,1,2,3'],
              params={'policy': policy, 'seed': POLICY_SEED})
    assert ros.spin_until(lambda: len(collect) >= EPISODES, 90), ros.logs()
    expected = core_reference('paper_biased', policy)
    for got, want in zip(collect, expected):
        assert got['trajectory'] == want['trajectory']
        assert got['objects'] == want['objects']
        assert got['reward'] == want['reward']
