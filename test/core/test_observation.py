"""Local views and positional matrices: the exact tensors the networks take."""
import numpy as np
import pytest

from sfda_ros.core.config import GameConfig
from sfda_ros.core.game import Game
from sfda_ros.core.observation import (local_views, make_memory, memory_planes_shape,
                                       MemoryPair, n_local_channels, NEVER_SEEN,
                                       positional_matrix, SeenMemory)
from sfda_ros.core.world import load_world


def test_per_agent_channels_self_first_then_others_walls_objects():
    world = load_world('central_room')
    objects = np.zeros((1, 49, 25), dtype=bool)
    objects[0, 3, 2] = True
    positions = np.array([[[2, 2], [4, 3], [30, 20]]])
    view = local_views(world.walls, objects, positions, 7, 'per_agent')
    assert view.shape == (1, 3, 5, 7, 7)
    # Observer 0 at (2, 2): itself centred in channel 0, agent 1 at offset (+2, +1) in ch. 1.
    assert view[0, 0, 0, 3, 3] == 1 and view[0, 0, 0].sum() == 1
    assert view[0, 0, 1, 5, 4] == 1 and view[0, 0, 1].sum() == 1
    assert view[0, 0, 2].sum() == 0          # agent 2 is out of sight
    # Observer 1: itself in ch. 0, agent 0 (lower index) in ch. 1, agent 2 in ch. 2.
    assert view[0, 1, 0, 3, 3] == 1 and view[0, 1, 1, 1, 2] == 1
    # Walls: x = 0 is wall, and x = -1 (outside the map) counts as wall too.
    assert view[0, 0, 3, 0, :].all() and view[0, 0, 3, 1, :].all()
    assert view[0, 0, 3, 2:, 2:].sum() == 0
    assert view[0, 0, 3, 2:, 0].all()        # y = -1 and y = 0
    assert view[0, 0, 4, 4, 3] == 1 and view[0, 0, 4].sum() == 1


def test_self_others_encoding_is_n_independent():
    world = load_world('central_room')
    objects = np.zeros((1, 49, 25), dtype=bool)
    positions = np.array([[[10, 10], [11, 10], [10, 11], [12, 12]]])
    view = local_views(world.walls, objects, positions, 7, 'self_others')
    assert view.shape[2] == n_local_channels(4, 'self_others') == 4
    assert view[0, 0, 1].sum() == 3 and view[0, 0, 0, 3, 3] == 1


def test_game_observation_shapes_and_planes():
    world = load_world('central_room')
    game = Game(world, GameConfig(), n_envs=2, seed=0)
    obs = game.observe()
    assert obs.local_view.shape == (2, 4, 6, 7, 7) and obs.local_view.dtype == np.float32
    assert obs.positions.shape == (2, 4, 2)
    assert obs.dc.shape == obs.adc.shape == (2, 4, 49, 25)
    assert (obs.adc == 3).all()                     # three others, all entire
    env = np.arange(2)[:, None]
    view_objects = obs.local_view[:, :, -1].sum(axis=(-2, -1))
    assert view_objects.shape == (2, 4)
    for e in range(2):                     # the objects plane counts the 7 x 7 window's objects
        for i in range(4):
            x, y = game.positions[e, i]
            window = game.objects[e, max(0, x - 3):x + 4, max(0, y - 3):y + 4]
            assert view_objects[e, i] == window.sum()
    assert obs.local_view[env, np.arange(4), 0, 3, 3].all()


def test_positional_matrix_is_one_hot():
    planes = positional_matrix(np.array([[[1, 2], [48, 24]]]), (49, 25))
    assert planes.shape == (1, 2, 49, 25)
    assert planes[0, 0, 1, 2] == 1 and planes[0, 1, 48, 24] == 1 and planes.sum() == 2


def test_seen_memory_ages_every_cell_since_it_was_in_view():
    memory = SeenMemory(1, 2, (12, 9), view_size=3)
    memory.update(np.array([[[1, 1], [8, 6]]]))
    memory.update(np.array([[[2, 1], [8, 6]]]))
    ages = memory.ages[0, 0]
    assert ages[3, 1] == 0 and ages[0, 0] == 1           # (0, 0) was seen one step ago
    assert ages[4, 1] == NEVER_SEEN
    assert memory.ages[0, 1, 8, 6] == 0 and memory.ages[0, 1, 7, 5] == 0
    planes = memory.planes(0.5)
    assert planes[0, 0, 0, 0] == 0.5 and planes[0, 0, 3, 1] == 1.0 and planes[0, 0, 4, 1] == 0
    memory.update(np.array([[[9, 5], [8, 7]]]))          # agent 0 jumped: a new episode
    assert (memory.ages[0, 0] < NEVER_SEEN).sum() == 9
    assert memory.ages[0, 1, 8, 5] == 1 and memory.ages[0, 1, 8, 8] == 0
    for _ in range(300):                                 # ages saturate, never wrap
        memory.update(np.array([[[9, 5], [8, 7]]]))
    assert memory.ages[0, 1, 8, 5] == NEVER_SEEN and memory.ages.max() == NEVER_SEEN


def test_the_teams_memory_also_counts_a_teammates_view_where_the_adc_is_above_0():
    positions = np.array([[[2, 2], [15, 5]]])
    adcs = np.zeros((1, 2, 20, 10))
    adcs[0, 0, 10:] = 1                       # agent 0: another DC covers x >= 10
    own = SeenMemory(1, 2, (20, 10), view_size=3)
    team = SeenMemory(1, 2, (20, 10), view_size=3, team=True)
    own.update(positions)
    team.update(positions, positions, adcs)
    assert own.ages[0, 0, 15, 5] == NEVER_SEEN and team.ages[0, 0, 15, 5] == 0
    assert (team.ages[0, 0] == 0).sum() == 9 + 9     # its view and the teammate's
    assert (team.ages[0, 1] == own.ages[0, 1]).all()  # agent 1's ADC is 0: its own view only
    moved = np.array([[[2, 3], [5, 5]]])      # agent 1 jumps to x = 5, where agent 0's ADC is 0
    team.update(moved, moved, adcs)
    assert team.ages[0, 0, 5, 5] == NEVER_SEEN and team.ages[0, 0, 15, 5] == 1
    with pytest.raises(ValueError, match="team's positions"):
        team.update(moved)


@pytest.mark.parametrize('agent_channels', ['per_agent', 'self_others'])
def test_the_views_of_some_observers_equal_those_slices_of_every_view(agent_channels):
    rng = np.random.default_rng(3)
    walls = rng.random((12, 9)) < 0.2
    objects = rng.random((2, 12, 9)) < 0.3
    positions = np.stack([rng.choice(np.argwhere(~walls), 6, replace=False) for _ in range(2)])
    every = local_views(walls, objects, positions, 5, agent_channels)
    for observers in ([3], [0, 5], [4, 1, 2]):
        some = local_views(walls, objects, positions, 5, agent_channels, observers=observers)
        assert np.array_equal(some, every[:, observers])


def test_a_memory_pair_keeps_the_own_memory_and_the_teams_side_by_side():
    """model.memory 'both': (B, N, 2, X, Y), [:, :, 0] as SeenMemory, [:, :, 1] as the team's."""
    positions = np.array([[[2, 2], [15, 5]]])
    adcs = np.zeros((1, 2, 20, 10))
    adcs[0, 0, 10:] = 1
    pair = make_memory('both', 1, 2, (20, 10), view_size=3)
    own = make_memory('seen', 1, 2, (20, 10), view_size=3)
    team = make_memory('team', 1, 2, (20, 10), view_size=3)
    assert isinstance(pair, MemoryPair) and pair.shape == (1, 2, 20, 10)
    assert make_memory('', 1, 2, (20, 10)) is None
    with pytest.raises(ValueError, match="model.memory 'all'"):
        make_memory('all', 1, 2, (20, 10))
    for step in ([[2, 2], [15, 5]], [[3, 2], [14, 5]], [[9, 9], [14, 4]]):   # a jump at the end
        step = np.array([step])
        ages = pair.update(step, step, adcs)
        assert ages.shape == (1, 2, 2, 20, 10)
        np.testing.assert_array_equal(ages[:, :, 0], own.update(step))
        np.testing.assert_array_equal(ages[:, :, 1], team.update(step, step, adcs))
    assert (ages[0, 0, 0] != ages[0, 0, 1]).any()        # the teammate's view differs
    planes = pair.planes(0.5)
    np.testing.assert_array_equal(planes[:, :, 1], team.planes(0.5))
    assert memory_planes_shape('both', (20, 10)) == (2, 20, 10)
    assert memory_planes_shape('seen', (20, 10)) == (20, 10)
    with pytest.raises(ValueError, match="team's positions"):
        pair.update(positions)
    pair.reset()
    assert (pair.ages == NEVER_SEEN).all()
