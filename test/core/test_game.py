"""Rules of the object collection game: each test fails if its rule breaks."""
import numpy as np
import pytest

from sfda_ros.core.config import GameConfig
from sfda_ros.core.dc import named_dc, rect_dc
from sfda_ros.core.game import action_between, ACTION_DELTAS, Game, GameError, HOLD
from sfda_ros.core.world import load_world

from core_helpers import box_game, place  # noqa: I100 - test helper beside this file

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def test_action_deltas_follow_y_up():
    assert ACTION_DELTAS.tolist() == [[0, 1], [0, -1], [-1, 0], [1, 0]]
    assert action_between((3, 3), (3, 4)) == UP
    assert action_between((3, 3), (2, 3)) == LEFT
    assert action_between((3, 3), (4, 4)) is None
    assert action_between((3, 3), (3, 3)) is None


def test_move_into_wall_is_blocked_and_penalised():
    game = box_game(1)
    place(game, [(1, 1)])
    result = game.step([[LEFT]])
    assert game.positions[0, 0].tolist() == [1, 1]
    assert result.collided[0, 0] and result.rewards[0, 0] == -1.0


def test_free_move_has_move_reward():
    game = box_game(1, reward_move=-0.01)
    place(game, [(1, 1)])
    result = game.step([[RIGHT]])
    assert game.positions[0, 0].tolist() == [2, 1]
    assert not result.collided[0, 0]
    assert result.rewards[0, 0] == pytest.approx(-0.01)


def test_move_into_agent_that_stays_is_blocked():
    game = box_game(2)
    place(game, [(1, 1), (2, 1)])
    result = game.step([[RIGHT, DOWN]])    # agent 1 bumps the wall below, so it stays
    assert game.positions[0].tolist() == [[1, 1], [2, 1]]
    assert result.collided[0].tolist() == [True, True]


def test_two_agents_into_one_cell_one_wins_at_random():
    winners = set()
    for seed in range(20):
        game = box_game(2, seed=seed)
        place(game, [(1, 2), (3, 2)])
        result = game.step([[RIGHT, LEFT]])
        cells = [tuple(p) for p in game.positions[0].tolist()]
        assert len(set(cells)) == 2, 'two agents share a cell'
        moved = [cells[0] == (2, 2), cells[1] == (2, 2)]
        assert sum(moved) == 1
        assert result.collided[0].tolist() == [not moved[0], not moved[1]]
        winners.add(moved.index(True))
    assert winners == {0, 1}, 'the winner of a contested cell must be drawn at random'


def test_swap_is_blocked_for_both():
    game = box_game(2)
    place(game, [(2, 2), (3, 2)])
    result = game.step([[RIGHT, LEFT]])
    assert game.positions[0].tolist() == [[2, 2], [3, 2]]
    assert result.collided[0].all()


def test_chain_moving_in_a_line_advances_together():
    game = box_game(3)
    place(game, [(1, 2), (2, 2), (3, 2)])
    result = game.step([[RIGHT, RIGHT, RIGHT]])
    assert game.positions[0].tolist() == [[2, 2], [3, 2], [4, 2]]
    assert not result.collided.any()


def test_chain_behind_a_blocked_leader_is_blocked():
    game = box_game(3)
    place(game, [(3, 2), (4, 2), (5, 2)])   # the leader at x = 5 hits the wall at x = 6
    result = game.step([[RIGHT, RIGHT, RIGHT]])
    assert game.positions[0].tolist() == [[3, 2], [4, 2], [5, 2]]
    assert result.collided[0].all()


def test_rotation_cycle_is_blocked():
    game = box_game(4)
    place(game, [(2, 2), (3, 2), (3, 3), (2, 3)])
    result = game.step([[RIGHT, UP, LEFT, DOWN]])
    assert game.positions[0].tolist() == [[2, 2], [3, 2], [3, 3], [2, 3]]
    assert result.collided[0].all()


def test_object_inside_dc_pays_outside_does_not_but_both_respawn():
    game = box_game(2, n_objects=2)
    game.set_dcs(np.stack([named_dc('entire', (7, 5)), rect_dc((7, 5), 4, 1, 5, 3)]))
    place(game, [(1, 1), (1, 3)], objects=[(2, 1), (2, 3)])
    result = game.step([[RIGHT, RIGHT]])
    assert result.collected[0].tolist() == [True, True]
    assert result.collected_in_dc[0].tolist() == [True, False]
    assert result.rewards[0].tolist() == [1.0, 0.0]
    assert game.objects[0].sum() == 2, 'collected objects respawn at once'
    assert not game.objects[0, 2, 1] and not game.objects[0, 2, 3]


def test_respawn_never_lands_on_agents_walls_or_objects():
    world = load_world('central_room')
    game = Game(world, GameConfig(), n_envs=8, seed=3)
    rng = np.random.default_rng(0)
    for _ in range(200):
        game.step(rng.integers(4, size=(8, 4)))
        assert (game.objects.sum(axis=(1, 2)) == 80).all()
        assert not (game.objects & ~world.object_area).any()
        env = np.arange(8)[:, None]
        assert not game.objects[env, game.positions[..., 0], game.positions[..., 1]].any()


def test_no_two_agents_ever_share_a_cell():
    world = load_world('central_room')
    game = Game(world, GameConfig(), n_envs=16, seed=1)
    rng = np.random.default_rng(1)
    while not game.done:
        game.step(rng.integers(4, size=(16, 4)))
        flat = game.positions[..., 0] * 25 + game.positions[..., 1]
        assert all(len(set(row)) == 4 for row in flat.tolist())
        assert not world.walls[game.positions[..., 0], game.positions[..., 1]].any()


def test_episode_is_h_steps_and_reset_restores_starts():
    world = load_world('central_room')
    game = Game(world, GameConfig(episode_steps=5), n_envs=2, seed=0)
    for k in range(5):
        assert not game.done
        result = game.step(np.zeros((2, 4), dtype=np.int64))
    assert result.done and game.done
    with pytest.raises(GameError, match='reset'):
        game.step(np.zeros((2, 4), dtype=np.int64))
    game.reset()
    assert game.t == 0
    assert game.positions[0].tolist() == [[22, 14], [26, 14], [22, 10], [26, 10]]


def test_same_seed_same_trajectory_other_seed_differs():
    def run(seed):
        world = load_world('central_room')
        game = Game(world, GameConfig(), n_envs=3, seed=seed)
        rng = np.random.default_rng(7)
        trace = []
        while not game.done:
            game.step(rng.integers(4, size=(3, 4)))
            trace.append((game.positions.copy(), game.objects.copy()))
        return trace
    first, again, other = run(11), run(11), run(12)
    assert all((a[0] == b[0]).all() and (a[1] == b[1]).all() for a, b in zip(first, again))
    assert any((a[1] != b[1]).any() for a, b in zip(first, other))


def test_batched_game_equals_independent_single_games():
    world = load_world('central_room')
    n_envs = 4
    batched = Game(world, GameConfig(), n_envs=n_envs, seed=5)
    singles = [Game(world, GameConfig(), n_envs=1, seed=5, env_ids=[k]) for k in range(n_envs)]
    rng = np.random.default_rng(2)
    for _ in range(120):
        actions = rng.integers(4, size=(n_envs, 4))
        result = batched.step(actions)
        for k, single in enumerate(singles):
            single_result = single.step(actions[k:k + 1])
            assert (single.positions[0] == batched.positions[k]).all()
            assert (single.objects[0] == batched.objects[k]).all()
            assert (single_result.rewards[0] == result.rewards[k]).all()


def test_bad_actions_and_dcs_raise_clear_errors():
    game = box_game(2)
    with pytest.raises(GameError, match='shape'):
        game.step([[0]])
    with pytest.raises(GameError, match=r'0\.\.3'):
        game.step([[0, 4]])
    with pytest.raises(GameError, match='integers'):
        game.step([[0.5, 1.0]])
    with pytest.raises(GameError, match='DCs have shape'):
        game.set_dcs(np.ones((2, 3, 3)))
    with pytest.raises(ValueError, match='binary'):
        game.set_dcs(np.full((2, 7, 5), 2))


def test_too_many_agents_or_objects_rejected():
    world = load_world('tiny')
    with pytest.raises(GameError, match='start cells'):
        Game(world, GameConfig(map='tiny', n_agents=9))
    with pytest.raises(GameError, match='do not fit'):
        Game(world, GameConfig(map='tiny', n_agents=2, n_objects=500))


def test_hold_stays_without_collision_and_blocks_others():
    game = box_game(2)
    place(game, [(1, 2), (2, 2)])
    result = game.step([[RIGHT, HOLD]])
    assert game.positions[0].tolist() == [[1, 2], [2, 2]]
    assert result.collided[0].tolist() == [True, False]
    assert result.rewards[0].tolist() == [-1.0, 0.0]


@pytest.mark.parametrize('n_objects', [3, 30])     # rejection sampling / free-cell list
def test_respawn_keeps_the_count_on_free_object_cells(n_objects):
    world = load_world('tiny')
    game = Game(world, GameConfig(map='tiny', n_agents=2, n_objects=n_objects,
                                  episode_steps=40), n_envs=4, seed=0)
    rng = np.random.default_rng(0)
    collected = resets = 0
    for _ in range(150):
        result = game.step(rng.integers(4, size=(4, 2)))
        collected += result.collected.sum()
        assert (game.objects.sum(axis=(1, 2)) == n_objects).all()
        assert not (game.objects & ~world.object_area).any()
        env = np.arange(4)[:, None]
        assert not game.objects[env, game.positions[..., 0], game.positions[..., 1]].any()
        if game.done:                      # the count holds across resets too
            game.reset()
            resets += 1
            assert (game.objects.sum(axis=(1, 2)) == n_objects).all()
    assert collected > 10 and resets == 3
