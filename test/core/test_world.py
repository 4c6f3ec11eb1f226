"""The paper's map and the map loader."""
import pytest

from sfda_ros.core.world import load_world, World, WorldError


def test_central_room_matches_the_baseline_map():
    world = load_world('central_room')
    assert world.shape == (49, 25)
    walls = world.walls
    assert walls[0].all() and walls[48].all() and walls[:, 0].all() and walls[:, 24].all()
    for x in range(20, 29):
        door = 23 <= x <= 25
        assert walls[x, 8] != door and walls[x, 16] != door
    for y in range(8, 17):
        door = 11 <= y <= 13
        assert walls[20, y] != door and walls[28, y] != door
    assert walls[1:48, 1:24].sum() == 9 * 4 - 4 - 12   # room walls minus doorways
    area = world.object_area
    assert not area[20:29, 8:17].any()
    assert area.sum() == 47 * 23 - 81
    assert world.start_cells[:4].tolist() == [[22, 14], [26, 14], [22, 10], [26, 10]]
    assert len(world.start_cells) == 8


def test_ascii_round_trip():
    world = load_world('central_room')
    again = World.from_ascii(world.to_ascii(), world.start_cells, name='copy')
    assert (again.walls == world.walls).all() and (again.object_area == world.object_area).all()


def test_bad_maps_name_the_problem(tmp_path):
    with pytest.raises(WorldError, match='different lengths'):
        World.from_ascii(['###', '##'], [[1, 0]])
    with pytest.raises(WorldError, match=r"unknown cell character\(s\) \['x'\]"):
        World.from_ascii(['#x#', '#.#', '###'], [[1, 1]])
    with pytest.raises(WorldError, match='is a wall'):
        World.from_ascii(['###', '#.#', '###'], [[0, 0]])
    with pytest.raises(WorldError, match='outside'):
        World.from_ascii(['###', '#.#', '###'], [[5, 1]])
    path = tmp_path / 'broken.yaml'
    path.write_text('rows: [\n')
    with pytest.raises(WorldError, match='not valid YAML'):
        load_world(str(path))
    path.write_text('rows: ["#"]\n')
    with pytest.raises(WorldError, match='start_cells'):
        load_world(str(path))
    with pytest.raises(WorldError, match='available'):
        load_world('atlantis')
