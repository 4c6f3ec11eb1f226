"""Scripted policies behave as documented."""
import numpy as np

from sfda_ros.core.baselines import distance_to_targets, make_scripted_policy
from sfda_ros.core.config import GameConfig
from sfda_ros.core.dc import aggregate_adc, load_scenario, named_dc
from sfda_ros.core.game import Game
from sfda_ros.core.world import load_world

from core_helpers import box_game, place  # noqa: I100


def test_bfs_distances():
    passable = np.ones((1, 5, 5), dtype=bool)
    passable[0, 2, 0:4] = False                        # a wall with a gap at y = 4
    targets = np.zeros_like(passable)
    targets[0, 0, 0] = True
    dist = distance_to_targets(passable, targets)
    assert dist[0, 1, 0] == 1 and dist[0, 4, 0] == 12


def test_greedy_steps_toward_nearest_object_in_own_dc():
    game = box_game(1, n_objects=0)
    place(game, [(3, 2)], objects=[(1, 2), (5, 3)])
    right_only = np.zeros((1, 1, 7, 5), dtype=bool)
    right_only[0, 0, 4:] = True
    game.set_dcs(right_only)
    policy = make_scripted_policy('greedy', seed=0)
    action = policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    assert action[0, 0] in (0, 3)        # up or right lead to (5, 3); left is nearer but out


def test_adc_greedy_sends_entire_agent_where_nobody_was_sent():
    world = load_world('central_room')
    case = load_scenario('pattern1', world.shape, 4).cases[0]   # 1-3 lower, agent 0 entire
    game = Game(world, GameConfig(), n_envs=8, seed=0)
    game.reset(case.dcs)
    policy = make_scripted_policy('adc_greedy', seed=0)
    upper = named_dc('upper', world.shape)
    in_upper = total = 0
    while not game.done:
        result = game.step(policy.act(game.walls, game.objects, game.positions, game.dcs,
                                      aggregate_adc(game.dcs)))
        got = result.collected[:, 0]
        total += got.sum()
        in_upper += upper[result.positions[got, 0, 0], result.positions[got, 0, 1]].sum()
    assert total > 20 and in_upper / total > 0.9


def test_greedy_beats_random_and_respects_dcs():
    world = load_world('central_room')
    case = load_scenario('exp2', world.shape, 4).cases[0]
    scores = {}
    for name in ('random', 'greedy'):
        game = Game(world, GameConfig(), n_envs=4, seed=0)
        game.reset(case.dcs)
        policy = make_scripted_policy(name, seed=0)
        reward = np.zeros(4)
        while not game.done:
            reward += game.step(policy.act(game.walls, game.objects, game.positions,
                                           game.dcs)).rewards.sum(axis=1)
        scores[name] = reward.mean()
    assert scores['greedy'] > scores['random'] + 150
