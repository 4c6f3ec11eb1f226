"""Procedural facility maps: reproducible, closed, connected where objects appear, and named
like any map."""

import numpy as np
import pytest

from sfda_ros.core import maps, procedural
from sfda_ros.core.config import GameConfig
from sfda_ros.core.game import Game
from sfda_ros.core.world import load_world, WorldError


@pytest.mark.parametrize('kind', procedural.KINDS)
@pytest.mark.parametrize('size', [(20, 12), (49, 25), (100, 60)])
def test_every_kind_at_every_size_is_closed_and_mostly_free(kind, size):
    walls = procedural.generate(kind, size, seed=3)
    assert walls.shape == size
    assert walls[0].all() and walls[-1].all() and walls[:, 0].all() and walls[:, -1].all()
    region = maps.largest_region(walls)
    inner = (size[0] - 2) * (size[1] - 2)
    assert region.sum() > 0.5 * inner, (kind, size, region.sum(), inner)
    assert not (region & walls).any()


def test_a_spec_gives_the_same_map_every_time_and_seeds_differ():
    a, b = load_world('procedural/7'), load_world('procedural/7')
    assert np.array_equal(a.walls, b.walls) and np.array_equal(a.start_cells, b.start_cells)
    shapes = {load_world(f'procedural/{s}').shape for s in range(8)}
    assert len(shapes) > 4                                       # sizes are drawn
    for s in range(8):
        x, y = load_world(f'procedural/{s}').shape
        assert procedural.MIN_SIZE[0] <= x <= procedural.MAX_SIZE[0]
        assert procedural.MIN_SIZE[1] <= y <= procedural.MAX_SIZE[1]
    kind, size, seed = procedural.parse_spec('procedural/aisles/64x40/12')
    assert (kind, size, seed) == ('aisles', (64, 40), 12)


def test_seed_names_keep_their_maps_and_never_draw_mixed():
    """procedural/<seed> draws from the four single kinds, so the names the held-out figures
    use still give the maps they were measured on (wall counts as before `mixed` existed)."""
    assert {procedural.parse_spec(f'procedural/{s}')[0] for s in range(400)} == set(
        procedural.DRAWN_KINDS)
    for spec, kind, shape, n_walls in [('procedural/1002', 'corridors', (76, 38), 509),
                                       ('procedural/1004', 'hall', (50, 40), 240),
                                       ('procedural/1009', 'aisles', (73, 60), 1614)]:
        assert procedural.parse_spec(spec)[:2] == (kind, shape)
        assert int(load_world(spec).walls.sum()) == n_walls


@pytest.mark.parametrize('size', [(20, 12), (40, 24), (60, 36), (100, 60)])
def test_mixed_zones_tile_the_floor_and_keep_their_least_size(size):
    counts = set()
    for seed in range(40):
        parts, cuts = procedural.zones(size, np.random.default_rng(seed))
        cover = np.zeros(size, dtype=int)
        for x0, x1, y0, y1 in parts:
            assert min(x1 - x0, y1 - y0) >= procedural.MIN_ZONE or len(parts) == 1
            cover[x0:x1, y0:y1] += 1
        for axis, at, lo, hi in cuts:            # the neighbours on a cut share its line
            line = cover[at, lo:hi] if axis == 0 else cover[lo:hi, at]
            assert (line >= 2).all()
        assert (cover >= 1).all() and len(cuts) == len(parts) - 1
        assert (cover == 1).sum() > 0.8 * cover.size          # the rest is only the cut lines
        counts.add(len(parts))
    # 20 x 12 has no room for a cut; the larger floors get 2 to 4 zones
    assert counts == ({1} if size == (20, 12) else {2, 3, 4})


@pytest.mark.parametrize('size', [(40, 24), (60, 36), (100, 60)])
def test_a_mixed_map_is_one_floor_and_differs_per_seed(size):
    walls_per_seed = [procedural.generate('mixed', size, seed) for seed in range(30)]
    for walls in walls_per_seed:
        # every free cell can be reached (the cuts' doorways, then _join_regions)
        assert maps.largest_region(walls).sum() == (~walls).sum()
    assert len({w.tobytes() for w in walls_per_seed}) == 30


def test_objects_appear_only_where_every_agent_can_reach():
    world = load_world('procedural/rooms/60x36/5')
    assert np.array_equal(world.object_area, maps.largest_region(world.walls))
    assert all(world.object_area[x, y] for x, y in world.start_cells)
    game = Game(world, GameConfig(n_agents=6, object_density=0.08), n_envs=2, seed=0)
    assert game.n_objects == round(0.08 * world.object_area.sum())
    assert (game.objects & ~world.object_area).sum() == 0
    assert game.objects.sum(axis=(1, 2)).tolist() == [game.n_objects] * 2


@pytest.mark.parametrize('spec, message', [
    ('procedural/', 'expected procedural/<seed>'),
    ('procedural/warehouse/3', "unknown kind 'warehouse'"),
    ('procedural/rooms/10x10/3', 'out of range'),
    ('procedural/rooms/axb/3', 'expected procedural/<seed>'),
    ('procedural/-4', 'must be >= 0'),
])
def test_a_bad_spec_is_one_clear_error(spec, message):
    with pytest.raises(WorldError, match=message):
        load_world(spec)
