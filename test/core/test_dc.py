"""DC library, ADC aggregation and scenarios."""
import numpy as np
import pytest

from sfda_ros.core.dc import (aggregate_adc, dc_from_spec, DCError, image_dc, load_scenario,
                              named_dc, rect_dc, validate_dc)

SHAPE = (49, 25)


def test_halves_match_the_paper():
    assert named_dc('half0', SHAPE)[:24].all() and not named_dc('half0', SHAPE)[24:].any()
    assert named_dc('half1', SHAPE)[24:].all() and not named_dc('half1', SHAPE)[:24].any()
    assert named_dc('half2', SHAPE)[:, :12].all() and not named_dc('half2', SHAPE)[:, 12:].any()
    assert named_dc('half3', SHAPE)[:, 12:].all() and not named_dc('half3', SHAPE)[:, :12].any()
    assert named_dc('entire', SHAPE).all()
    for alias, name in [('left', 'half0'), ('right', 'half1'), ('lower', 'half2'),
                        ('upper', 'half3')]:
        assert (named_dc(alias, SHAPE) == named_dc(name, SHAPE)).all()


def test_unknown_name_lists_the_choices():
    with pytest.raises(DCError, match='half0'):
        named_dc('middle', SHAPE)


def test_rect_is_inclusive_and_validated():
    dc = rect_dc(SHAPE, 2, 3, 4, 5)
    assert dc.sum() == 9 and dc[2, 3] and dc[4, 5] and not dc[5, 5]
    with pytest.raises(DCError, match='x0 <= x1'):
        rect_dc(SHAPE, 5, 0, 4, 3)
    with pytest.raises(DCError, match='outside'):
        rect_dc(SHAPE, 60, 0, 70, 3)


def test_validate_rejects_wrong_shape_and_non_binary():
    assert validate_dc(np.ones(SHAPE), SHAPE).dtype == bool
    with pytest.raises(DCError, match=r'shape \(25, 49\)'):
        validate_dc(np.ones((25, 49)), SHAPE)
    with pytest.raises(DCError, match='binary'):
        validate_dc(np.full(SHAPE, 0.5), SHAPE)
    with pytest.raises(DCError, match='dtype'):
        validate_dc(np.full(SHAPE, 'a'), SHAPE)


def test_paper_check_exp2_adc_of_agent0():
    """Exp 2: agents 1-3 get half0, half1, half2 -> agent 0's ADC is 2 lower, 1 upper."""
    case = load_scenario('exp2', SHAPE, 4).cases[0]
    adc = aggregate_adc(case.dcs)
    assert (adc[0][:, :12] == 2).all()
    assert (adc[0][:, 12:] == 1).all()


def test_adc_is_sum_of_the_others_for_any_n():
    rng = np.random.default_rng(0)
    for n_agents in (1, 2, 5):
        dcs = rng.random((3, n_agents) + SHAPE) < 0.5
        adc = aggregate_adc(dcs)
        for i in range(n_agents):
            others = [j for j in range(n_agents) if j != i]
            expected = dcs[:, others].sum(axis=1) if others else np.zeros((3,) + SHAPE)
            assert (adc[:, i] == expected).all()


def test_paper_biased_has_16_cases_with_entire_rotating():
    scenario = load_scenario('paper_biased', SHAPE, 4)
    assert len(scenario.cases) == 16
    for k in range(4):
        for agent in range(4):
            case = scenario.cases[4 * k + agent]
            assert case.dc_names[agent] == 'entire'
            assert all(case.dc_names[j] == f'half{k}' for j in range(4) if j != agent)


def test_patterns_follow_reference():
    assert load_scenario('pattern1', SHAPE, 4).cases[0].dc_names == (
        'entire', 'half2', 'half2', 'half2')
    assert load_scenario('pattern2', SHAPE, 4).cases[0].dc_names == (
        'half1', 'half1', 'half1', 'entire')
    random = load_scenario('random', SHAPE, 4)
    case = random.draw(np.random.default_rng(0), SHAPE, 4)
    assert case.dcs.shape == (4,) + SHAPE
    assert set(case.dc_names) <= set(random.random_dcs)


def test_broken_scenarios_name_the_problem(tmp_path):
    bad_yaml = tmp_path / 'bad.yaml'
    bad_yaml.write_text('cases: [unclosed\n')
    with pytest.raises(DCError, match='not valid YAML'):
        load_scenario(str(bad_yaml), SHAPE, 4)
    wrong_count = tmp_path / 'count.yaml'
    wrong_count.write_text('cases:\n  - dcs: [entire, half0]\n')
    with pytest.raises(DCError, match='2 DCs for 4 agents'):
        load_scenario(str(wrong_count), SHAPE, 4)
    unknown = tmp_path / 'unknown.yaml'
    unknown.write_text('cases:\n  - dcs: [entire, half0, half9, half1]\n')
    with pytest.raises(DCError, match='half9'):
        load_scenario(str(unknown), SHAPE, 4)
    with pytest.raises(DCError, match='no scenarios named'):
        load_scenario('no_such_scenario', SHAPE, 4)


def test_spec_forms(tmp_path):
    assert dc_from_spec({'rect': [0, 0, 1, 1]}, SHAPE).sum() == 4
    grid = np.zeros(SHAPE, dtype=int)
    grid[3, 4] = 1
    assert dc_from_spec(grid.tolist(), SHAPE)[3, 4]
    with pytest.raises(DCError, match='expected a name'):
        dc_from_spec({'circle': 3}, SHAPE)


def test_pgm_image_dark_is_in_dc_top_row_is_top(tmp_path):
    pixels = np.full((25, 49), 255, dtype=np.uint8)   # (rows top-first, columns)
    pixels[0, 5] = 0                                 # top row -> y = 24
    path = tmp_path / 'area.pgm'
    path.write_bytes(b'P5\n# a comment\n49 25\n255\n' + pixels.tobytes())
    dc = image_dc(str(path), SHAPE)
    assert dc.sum() == 1 and dc[5, 24]
    small = tmp_path / 'small.pgm'
    small.write_bytes(b'P5\n3 3\n255\n' + bytes(9))
    with pytest.raises(DCError, match='3 x 3 pixels'):
        image_dc(str(small), SHAPE)
    with pytest.raises(DCError, match='not an image'):
        (tmp_path / 'x.pgm').write_bytes(b'GIF89a')
        image_dc(str(tmp_path / 'x.pgm'), SHAPE)
    with pytest.raises(DCError, match='does not exist'):
        image_dc(str(tmp_path / 'none.png'), SHAPE)
    # PNG (colour, via Pillow) reads the same way: the mean of the channels decides.
    from PIL import Image
    rgb = np.full((25, 49, 3), 255, dtype=np.uint8)
    rgb[24, 0] = (0, 0, 90)                          # bottom-left, mean 30 -> dark
    Image.fromarray(rgb).save(tmp_path / 'area.png')
    png = image_dc(str(tmp_path / 'area.png'), SHAPE)
    assert png.sum() == 1 and png[0, 0]


def test_schedule_reassigns_from_its_step_on():
    case = load_scenario('shift', SHAPE, 4).cases[0]
    assert [c.step for c in case.schedule] == [100]
    for step, want in ((0, 'half2'), (99, 'half2'), (100, 'half3'), (199, 'half3')):
        dcs, names = case.assignment_at(step)
        assert names == ('entire', want, want, want)
        assert np.array_equal(dcs[1], named_dc(want, SHAPE))


@pytest.mark.parametrize('schedule,match', [
    ('[{step: 0, dcs: [entire, entire]}]', 'integers >= 1'),
    ('[{step: 5, dcs: [entire, entire]}, {step: 5, dcs: [entire, entire]}]', 'increasing'),
    ('[{step: 5}]', 'mapping with step and dcs'),
    ('[{step: 5, dcs: [entire]}]', 'step 5 gives 1 DCs for 2 agents'),
    ('[{step: 5, dcs: [entire, half7]}]', 'half7'),
])
def test_broken_schedules_name_the_problem(tmp_path, schedule, match):
    path = tmp_path / 'bad_schedule.yaml'
    path.write_text(f'cases:\n  - dcs: [entire, half0]\n    schedule: {schedule}\n')
    with pytest.raises(DCError, match=match):
        load_scenario(str(path), SHAPE, 2)


def test_rollout_applies_the_schedule_at_its_step():
    from sfda_ros.core.config import GameConfig
    from sfda_ros.core.rollout import run_episodes
    from sfda_ros.core.world import load_world
    world = load_world('central_room')
    case = load_scenario('shift', world.shape, 4).cases[0]
    seen = []

    def act(game):
        seen.append((game.t, game.dcs[0, 1].copy()))
        return np.zeros((game.n_envs, 4), dtype=np.int64)
    run_episodes(world, GameConfig(episode_steps=120), case.dcs, act, 1, schedule=case.schedule)
    for t, dc in seen:
        assert np.array_equal(dc, named_dc('half2' if t < 100 else 'half3', world.shape)), t


def test_polygon_dc_takes_cells_at_least_half_inside():
    from sfda_ros.core.dc import polygon_dc
    shape, res, origin = (10, 6), 0.5, (-1.0, 2.0)       # x in [-1, 4), y in [2, 5)
    # Square x in [0, 1.0], y in [2.5, 3.5]: exactly cells x 2..3, y 1..2.
    dc = polygon_dc(['0,2.5', '1.0,2.5', '1.0,3.5', '0,3.5'], shape, res, origin)
    assert np.argwhere(dc).tolist() == [[2, 1], [2, 2], [3, 1], [3, 2]]
    # A right triangle: cell (2, 1) lies wholly inside; its hypotenuse cuts cells (3, 1) and
    # (2, 2), which keep 6 of their 16 samples inside (under half): out.
    tri = polygon_dc([[0, 2.5], [1.0, 2.5], [0, 3.5]], shape, res, origin)
    assert np.argwhere(tri).tolist() == [[2, 1]]
    with pytest.raises(DCError, match='covers no cell of the map by half'):     # a sliver
        polygon_dc([[0, 2.5], [0.1, 2.5], [0.1, 3.5], [0, 3.5]], shape, res, origin)
    with pytest.raises(DCError, match='covers no cell of the map'):
        polygon_dc([[50, 50], [51, 50], [51, 51]], shape, res, origin)
    with pytest.raises(DCError, match='at least 3 vertices'):
        polygon_dc(['0,0', '1,1'], shape, res, origin)
    with pytest.raises(DCError, match='expected x,y'):
        polygon_dc(['0,0', '1,a', '2,2'], shape, res, origin)


def test_dc_image_drawn_over_a_finer_map_is_resampled(tmp_path):
    from PIL import Image
    import yaml
    from sfda_ros.core.dc import world_image_dc
    pixels = np.full((40, 60), 255, dtype=np.uint8)        # 3 m x 2 m at 0.05 m
    pixels[-20:, :20] = 0                                  # lower-left 1 m x 1 m is dark
    Image.fromarray(pixels).save(tmp_path / 'area.png')
    (tmp_path / 'area.yaml').write_text(yaml.safe_dump(
        {'image': 'area.png', 'resolution': 0.05, 'origin': [0.0, 0.0, 0.0]}))
    dc = world_image_dc(str(tmp_path / 'area.yaml'), (6, 4), 0.5, (0.0, 0.0))
    assert np.argwhere(dc).tolist() == [[0, 0], [0, 1], [1, 0], [1, 1]]
    with pytest.raises(DCError, match='covers no cell'):
        world_image_dc(str(tmp_path / 'area.yaml'), (6, 4), 0.5, (100.0, 0.0))
    with pytest.raises(DCError, match='does not exist'):
        (tmp_path / 'bad.yaml').write_text(yaml.safe_dump(
            {'image': 'none.png', 'resolution': 0.05, 'origin': [0, 0, 0]}))
        world_image_dc(str(tmp_path / 'bad.yaml'), (6, 4), 0.5, (0.0, 0.0))
