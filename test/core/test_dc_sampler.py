"""Training DC distributions: the paper's uniform draw and the richer users' mixture."""

import numpy as np
import pytest

from sfda_ros.core.dc import DCError, named_dc, QUADRANT_DCS, TRAINING_DCS
from sfda_ros.core.dc_sampler import DCSampler, MIN_OBJECT_CELLS
from sfda_ros.core.world import load_world

WORLD = load_world('central_room')


def sampler(kind, n_agents=4):
    return DCSampler(kind, TRAINING_DCS, WORLD.object_area, n_agents)


def test_uniform_is_the_paper_draw_on_the_same_random_stream():
    s = sampler('uniform')
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    drawn = s.draw(a, 16)
    choice = b.integers(0, 5, size=(16, 4))
    assert drawn.shape == (16, 4) + WORLD.shape and drawn.dtype == bool
    assert np.array_equal(drawn, s.library[choice])


def test_quadrants_tile_the_map():
    quads = np.stack([named_dc(q, WORLD.shape) for q in QUADRANT_DCS]).astype(int)
    assert (quads.sum(axis=0) == 1).all()
    assert quads[0][0, 0] and quads[3][-1, -1]                # lower left, upper right
    assert np.array_equal(named_dc('upper_left', WORLD.shape), quads[2].astype(bool))


def classify(team):
    """'biased' (k agents on one region, the rest entire), 'cover3' (three distinct
    quadrants + entire) or 'other'."""
    entire = team.all(axis=(1, 2))
    rest = team[~entire]
    if 0 < len(rest) < len(team) and all(np.array_equal(r, rest[0]) for r in rest):
        return 'biased'
    quads = [named_dc(q, WORLD.shape) for q in QUADRANT_DCS]
    if entire.sum() == 1 and len({next((i for i, q in enumerate(quads)
                                        if np.array_equal(q, r)), -1) for r in rest}
                                 - {-1}) == 3:
        return 'cover3'
    return 'other'


def test_rich_draws_the_shapes_users_publish_and_the_team_patterns():
    rng = np.random.default_rng(0)
    teams = sampler('rich').draw(rng, 600)
    cells = (teams & WORLD.object_area).sum(axis=(2, 3))
    assert cells.min() >= MIN_OBJECT_CELLS                    # never a DC without objects
    kinds = [classify(t) for t in teams]
    uniform = [classify(t) for t in sampler('uniform').draw(np.random.default_rng(0), 600)]
    assert kinds.count('biased') > 3 * uniform.count('biased')
    assert kinds.count('cover3') >= 10 and uniform.count('cover3') == 0
    flat = teams.reshape(-1, *WORLD.shape)
    named = [named_dc(n, WORLD.shape) for n in TRAINING_DCS + QUADRANT_DCS]
    others = [dc for dc in flat if not any(np.array_equal(dc, n) for n in named)]
    assert len(others) > 0.1 * len(flat)                      # rectangles and unions
    assert len({dc.tobytes() for dc in others}) > 0.5 * len(others)


def test_rich_is_seeded_and_works_for_any_team_size():
    a = sampler('rich', 3).draw(np.random.default_rng(7), 20)
    b = sampler('rich', 3).draw(np.random.default_rng(7), 20)
    assert np.array_equal(a, b) and a.shape[1] == 3
    assert sampler('rich', 1).draw(np.random.default_rng(7), 5).shape[1] == 1


def test_open_share_gives_whole_teams_entire_and_zero_keeps_the_old_draw():
    area = sampler('rich', 4).object_area
    draw = DCSampler('rich', TRAINING_DCS, area, 4, open_share=0.3).draw(
        np.random.default_rng(3), 2000)
    open_teams = draw.reshape(2000, -1).all(axis=1).mean()
    assert 0.25 < open_teams < 0.35                     # 0.3 + the mixture's 0.04 %
    before = sampler('rich', 4).draw(np.random.default_rng(5), 50)
    with_zero = DCSampler('rich', TRAINING_DCS, area, 4, open_share=0.0).draw(
        np.random.default_rng(5), 50)
    assert np.array_equal(before, with_zero)
    with pytest.raises(DCError, match='open_share'):
        DCSampler('rich', TRAINING_DCS, area, 4, open_share=1.5)


def test_unknown_sampler_is_named():
    with pytest.raises(DCError, match='unknown DC sampler'):
        sampler('fancy')


@pytest.mark.parametrize('map_name', ['central_room', 'procedural/aisles/100x60/3',
                                      'procedural/rooms/20x12/4'])
def test_random_polygons_are_filled_areas_with_objects_and_often_not_rectangles(map_name):
    world = load_world(map_name)
    s = DCSampler('rich', TRAINING_DCS, world.object_area, 4)
    rng = np.random.default_rng(1)
    polygons = [s.random_polygon(rng) for _ in range(40)]
    quadrants = [named_dc(q, world.shape) for q in QUADRANT_DCS]
    need = min(MIN_OBJECT_CELLS, world.object_area.sum())
    not_boxes = 0
    for dc in polygons:
        assert dc.shape == world.shape and (dc & world.object_area).sum() >= need
        xs, ys = np.nonzero(dc)
        box = (xs.max() - xs.min() + 1) * (ys.max() - ys.min() + 1)
        not_boxes += dc.sum() < 0.9 * box           # cut corners: not its bounding box
    fallbacks = sum(any(np.array_equal(dc, q) for q in quadrants) for dc in polygons)
    assert fallbacks <= 4, fallbacks
    assert not_boxes >= 30, not_boxes
    assert len({dc.tobytes() for dc in polygons}) == len(polygons)
