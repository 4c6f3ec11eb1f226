"""map_server maps (YAML + PGM / PNG via Pillow) and occupancy grids to game grids."""

import numpy as np
from PIL import Image
import pytest
import yaml

from sfda_ros.core import maps
from sfda_ros.core.world import load_world, WorldError


def write_map(folder, pixels, resolution=0.05, origin=(-1.0, -2.0, 0.0), name='facility',
              fmt='pgm', **fields):
    """Write (H, W) uint8 `pixels` (row 0 = top, 254 free, 0 occupied, 205 unknown) as a map."""
    image = f'{name}.{fmt}'
    Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(folder / image)
    data = {'image': image, 'resolution': resolution, 'origin': list(origin), 'negate': 0,
            'occupied_thresh': 0.65, 'free_thresh': 0.25, **fields}
    path = folder / f'{name}.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


def room(width=40, height=30, wall=2):
    """A free room with a `wall`-pixel border and a 4 x 4 pillar whose lower-left is (20, 10)."""
    pixels = np.full((height, width), 254, dtype=np.uint8)
    pixels[:wall] = pixels[-wall:] = 0
    pixels[:, :wall] = pixels[:, -wall:] = 0
    pixels[height - 14:height - 10, 20:24] = 0      # rows from the top: y 10..13
    return pixels


def test_cells_of_ten_pixels_are_free_only_if_every_pixel_is(tmp_path):
    world = load_world(write_map(tmp_path, room()), cell_size=0.5)    # 10 x 10 pixels per cell
    assert world.shape == (4, 3)
    assert world.resolution == 0.5 and world.origin == (-1.0, -2.0)
    # Border cells hold the 2-pixel wall; the pillar (x 20..23, y 10..13) is in cell (2, 1).
    expected = np.ones((4, 3), dtype=bool)
    expected[1, 1] = False
    assert (world.walls == expected).all()
    assert world.object_area.sum() == 1


def test_partly_covered_cells_and_non_integer_cell_sizes():
    pixels = np.full((20, 30), 254, dtype=np.uint8)
    pixels[20 - 1 - 5, 7] = 0                        # one occupied pixel at x = 7, y = 5
    occupancy = maps.occupancy_from_image(pixels.astype(float), None)
    walls = maps.grid_walls(occupancy, 0.1, 0.25)    # 2.5 pixels per cell
    assert walls.shape == (12, 8)
    # The pixel spans x in [0.7, 0.8) m, y in [0.5, 0.6): it overlaps cells x 2 ([0.5, 0.75))
    # and 3 ([0.75, 1.0)), y 2. Both are walls; no other inner cell is.
    blocked = np.argwhere(walls[1:-1, 1:-1]) + 1
    assert blocked.tolist() == [[2, 2], [3, 2]]
    exact = maps.grid_walls(occupancy, 0.1, 0.2)     # 2 pixels per cell: only cell (3, 2)
    assert exact.shape == (15, 10)
    assert (np.argwhere(exact[1:-1, 1:-1]) + 1).tolist() == [[3, 2]]


def test_unknown_and_modes(tmp_path):
    pixels = room()
    pixels[14:16, 5:7] = 205                         # unknown (p = 0.196 -> trinary: free!)
    world = load_world(write_map(tmp_path, pixels, resolution=0.1), cell_size=0.1)
    assert not world.walls[5, 14]                    # 205 is below free_thresh 0.25: free
    pixels[14:16, 5:7] = 128                         # p = 0.5: between thresholds -> unknown
    world = load_world(write_map(tmp_path, pixels, resolution=0.1, name='b'), cell_size=0.1)
    assert world.walls[5, 14] and world.walls[6, 15]
    negated = load_world(write_map(tmp_path, 254 - room(), resolution=0.1, name='n', negate=1))
    assert (negated.walls == load_world(write_map(tmp_path, room(), resolution=0.1,
                                                  name='p')).walls).all()
    raw = np.where(room() == 0, 100, 0).astype(np.uint8)
    raw[5, 5] = 255                                  # raw: > 100 is unknown
    raw_world = load_world(write_map(tmp_path, raw, resolution=0.1, name='r', mode='raw'))
    assert raw_world.walls[5, 30 - 1 - 5] and not raw_world.walls[10, 10]


def test_png_with_alpha_and_colour(tmp_path):
    rgba = np.zeros((30, 40, 4), dtype=np.uint8)
    rgba[..., :3] = room()[..., None]
    rgba[..., 3] = 255
    rgba[10, 10, 3] = 0                              # transparent -> unknown -> wall
    Image.fromarray(rgba, 'RGBA').save(tmp_path / 'c.png')
    (tmp_path / 'c.yaml').write_text(yaml.safe_dump(
        {'image': 'c.png', 'resolution': 0.1, 'origin': [0, 0, 0], 'free_thresh': 0.25,
         'occupied_thresh': 0.65, 'negate': 0}))
    world = load_world(str(tmp_path / 'c.yaml'))
    assert world.shape == (40, 30)
    assert world.walls[10, 30 - 1 - 10] and not world.walls[11, 30 - 1 - 10]


def test_occupancy_grid_data_matches_the_image_path():
    grid = np.zeros((30, 40), dtype=np.int8)         # rows from the bottom, as in the message
    grid[:, 0] = 100
    grid[3, 5] = -1
    occupancy = maps.occupancy_from_grid(grid.reshape(-1), 40, 30)
    walls = maps.grid_walls(occupancy, 0.05, 0.05)
    assert walls[5, 3] and not walls[6, 3] and walls[0, 10]
    with pytest.raises(maps.MapError, match='cells for'):
        maps.occupancy_from_grid(grid.reshape(-1)[:-1], 40, 30)


def test_start_cells_spread_over_the_largest_region(tmp_path):
    world = load_world(write_map(tmp_path, room(80, 60)), cell_size=0.1)   # 40 x 30 cells
    starts = world.start_cells
    assert len(starts) == maps.N_START_CELLS
    assert not world.walls[starts[:, 0], starts[:, 1]].any()
    assert len({tuple(s) for s in starts}) == len(starts)
    # Farthest-point order: the first four are far apart (>= 10 cells pairwise).
    first = starts[:4]
    gaps = np.abs(first[:, None] - first[None]).sum(-1)[np.triu_indices(4, 1)]
    assert gaps.min() >= 10


@pytest.mark.parametrize('change, message', [
    ({'image': 'missing.pgm'}, 'does not exist'),
    ({'resolution': 0}, 'resolution = 0'),
    ({'resolution': 'fine'}, 'not a finite number'),
    ({'origin': [0, 0]}, 'expected \\[x, y, yaw\\]'),
    ({'origin': [0, 0, 0.5]}, 'yaw'),
    ({'mode': 'colour'}, 'mode'),
    ({'free_thresh': 0.9}, 'free_thresh'),
])
def test_bad_map_files_name_the_problem(tmp_path, change, message):
    path = write_map(tmp_path, room())
    data = yaml.safe_load(open(path))
    data.update(change)
    open(path, 'w').write(yaml.safe_dump(data))
    with pytest.raises(WorldError, match=message):
        load_world(path, cell_size=0.5)


def test_bad_images_and_cell_sizes(tmp_path):
    path = write_map(tmp_path, room())
    (tmp_path / 'facility.pgm').write_bytes(b'not an image at all')
    with pytest.raises(WorldError, match='not an image'):
        load_world(path)
    path = write_map(tmp_path, room(), name='ok')
    with pytest.raises(WorldError, match='finer than'):
        load_world(path, cell_size=0.01)
    with pytest.raises(WorldError, match='at least 3 x 3'):
        load_world(path, cell_size=1.0)
    with pytest.raises(WorldError, match='applies to map_server maps'):
        load_world('tiny', cell_size=0.5)
