"""Occupancy maps (nav2 map_server YAML + image, or an OccupancyGrid's data) to game grids.

A map_server map is a YAML file::

    image: facility.pgm          # PGM or PNG, relative to the YAML file
    resolution: 0.05             # metres per pixel
    origin: [-10.0, -5.0, 0.0]   # map-frame pose of the lower-left pixel's corner (yaw must be 0)
    negate: 0
    occupied_thresh: 0.65
    free_thresh: 0.25
    mode: trinary                # trinary | scale | raw

Each pixel gets an occupancy p as map_server computes it: p = (255 - v) / 255 (v / 255 with
negate), with v the mean of the colour channels; a transparent pixel (alpha < 255, trinary
and scale) is unknown; in raw mode p = v / 100 and v > 100 is unknown. A pixel is free when
p <= free_thresh.

The game grid tiles the map from its origin with square cells of `cell_size` metres; cells that
would stick out past the image's right or top edge are dropped. **A cell is free only if every
pixel it overlaps, even partly, is free** (the robot fits anywhere in it); anything occupied or
unknown makes it a wall. The grid keeps the map's origin, and its resolution is the cell size.
Every array here is indexed [x, y] (y = 0 at the bottom), images [row, column] (row 0 at top).
"""

from __future__ import annotations

import math
import os

import numpy as np

MODES = ('trinary', 'scale', 'raw')
# How many start cells a map_server map offers (agents take the first N).
N_START_CELLS = 32


class MapError(ValueError):
    """A map file, map image or occupancy grid is malformed or does not fit the game."""


def read_image(path: str) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a PGM / PNG / any Pillow image.

    Returns:
        value (H, W) float64 in [0, 255] (the mean of the colour channels) and alpha (H, W)
        float64 in [0, 255] or None; row 0 is the top of the image.
    """
    from PIL import Image, UnidentifiedImageError
    try:
        with Image.open(path) as image:
            image.load()
            bands = image.getbands()
            if image.mode in ('I', 'I;16', 'I;16B', 'F'):
                # 16-bit / float images: scale to 0..255 as an 8-bit image would read.
                data = np.asarray(image, dtype=np.float64)
                top = 65535.0 if image.mode.startswith('I') else max(float(data.max()), 1.0)
                return data * (255.0 / top), None
            has_alpha = 'A' in bands or 'transparency' in image.info
            rgba = image.convert('RGBA' if has_alpha else 'RGB')
    except FileNotFoundError as exc:
        raise MapError(f'map image {path!r} does not exist') from exc
    except UnidentifiedImageError as exc:
        raise MapError(f'map image {path!r} is not an image Pillow can read') from exc
    except OSError as exc:
        raise MapError(f'cannot read map image {path!r}: {exc}') from exc
    pixels = np.asarray(rgba, dtype=np.float64)
    alpha = pixels[..., 3] if has_alpha else None
    return pixels[..., :3].mean(axis=-1), alpha


def occupancy_from_image(value: np.ndarray, alpha: np.ndarray | None, mode: str = 'trinary',
                         negate: bool = False) -> np.ndarray:
    """map_server's occupancy of every pixel: (H, W) float in [0, 1], NaN where unknown."""
    if mode not in MODES:
        raise MapError(f'map mode {mode!r}: expected one of {list(MODES)}')
    if mode == 'raw':
        occupancy = np.where(value > 100, np.nan, value / 100.0)
    else:
        occupancy = (value if negate else 255.0 - value) / 255.0
        if alpha is not None:
            occupancy = np.where(alpha < 255, np.nan, occupancy)
    return occupancy


def occupancy_from_grid(data, width: int, height: int) -> np.ndarray:
    """An OccupancyGrid's data (row-major from the lower-left cell, -1 unknown, 0..100) as
    (H, W) occupancy in [0, 1] (NaN unknown), row 0 at the top like an image."""
    cells = np.asarray(data, dtype=np.float64)
    if width <= 0 or height <= 0 or cells.size != width * height:
        raise MapError(f'occupancy grid has {cells.size} cells for {width} x {height}')
    cells = cells.reshape(height, width)[::-1]
    return np.where((cells < 0) | (cells > 100), np.nan, cells / 100.0)


def grid_walls(occupancy: np.ndarray, resolution: float, cell_size: float,
               free_thresh: float = 0.25) -> np.ndarray:
    """Game walls (X, Y) bool from pixel occupancy (H, W), the rule in the module docstring."""
    if not (math.isfinite(resolution) and resolution > 0):
        raise MapError(f'map resolution {resolution!r}: expected a positive number of metres')
    if not (math.isfinite(cell_size) and cell_size > 0):
        raise MapError(f'cell size {cell_size!r}: expected a positive number of metres')
    if cell_size < resolution * (1 - 1e-9):
        raise MapError(f'cell size {cell_size} m is finer than the map resolution '
                       f'{resolution} m')
    height, width = occupancy.shape
    blocked = ~(occupancy <= free_thresh)              # NaN (unknown) compares False -> blocked
    blocked = blocked[::-1].T.astype(np.int64)         # (W, H) indexed [x, y], y up
    pixels_per_cell = cell_size / resolution
    nx = int(math.floor(width / pixels_per_cell + 1e-9))
    ny = int(math.floor(height / pixels_per_cell + 1e-9))
    if nx < 3 or ny < 3:
        raise MapError(f'a {width} x {height} pixel map at {resolution} m gives only {nx} x {ny} '
                       f'cells of {cell_size} m; the game needs at least 3 x 3')
    # Pixel range [lo, hi) each cell overlaps; the tolerance keeps exact multiples exact.
    edges_x = np.arange(nx + 1) * pixels_per_cell
    edges_y = np.arange(ny + 1) * pixels_per_cell
    lo_x, hi_x = np.floor(edges_x[:-1] + 1e-9).astype(int), np.ceil(edges_x[1:] - 1e-9)
    lo_y, hi_y = np.floor(edges_y[:-1] + 1e-9).astype(int), np.ceil(edges_y[1:] - 1e-9)
    hi_x, hi_y = np.minimum(hi_x.astype(int), width), np.minimum(hi_y.astype(int), height)
    # Summed-area table: blocked pixels in [x0, x1) x [y0, y1) in O(1) per cell.
    table = np.zeros((width + 1, height + 1), dtype=np.int64)
    table[1:, 1:] = blocked.cumsum(0).cumsum(1)
    x0, x1 = lo_x[:, None], hi_x[:, None]
    y0, y1 = lo_y[None, :], hi_y[None, :]
    count = table[x1, y1] - table[x0, y1] - table[x1, y0] + table[x0, y0]
    walls = count > 0
    # The game's rules assume a closed world: the border is always wall.
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    return walls


def region_labels(cells: np.ndarray) -> tuple[np.ndarray, int]:
    """(X, Y) int32 labels of the 4-connected regions of the True `cells` (0: not a cell),
    numbered in the order of their first cell (row-major), and how many there are."""
    labels = np.zeros(cells.shape, dtype=np.int32)
    count = 0
    width, height = cells.shape
    for start in zip(*np.nonzero(cells)):
        if labels[start]:
            continue
        count += 1
        labels[start] = count
        stack = [start]
        while stack:
            x, y = stack.pop()
            for nx_, ny_ in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
                if 0 <= nx_ < width and 0 <= ny_ < height and cells[nx_, ny_] and \
                        not labels[nx_, ny_]:
                    labels[nx_, ny_] = count
                    stack.append((nx_, ny_))
    return labels, count


def largest_region(walls: np.ndarray) -> np.ndarray:
    """(X, Y) bool: the largest 4-connected free region (the first of equal ones; all False
    when no cell is free)."""
    labels, count = region_labels(~walls)
    if count == 0:
        return np.zeros(walls.shape, dtype=bool)
    sizes = np.bincount(labels.ravel(), minlength=count + 1)[1:]
    return labels == int(np.argmax(sizes)) + 1


def spread_start_cells(walls: np.ndarray, count: int = N_START_CELLS) -> np.ndarray:
    """(S, 2) [x, y] free cells spread over the largest connected free region.

    Deterministic: the free cell nearest the region's centroid first, then farthest-point
    sampling (each next cell is the one farthest from those already chosen).
    """
    cells = np.argwhere(largest_region(walls))                         # (F, 2)
    if len(cells) == 0:
        raise MapError('the map has no free cell at this cell size')
    centre = cells.mean(axis=0)
    chosen = [int(np.argmin(((cells - centre) ** 2).sum(axis=1)))]
    distance = ((cells - cells[chosen[0]]) ** 2).sum(axis=1)
    for _ in range(min(count, len(cells)) - 1):
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, ((cells - cells[chosen[-1]]) ** 2).sum(axis=1))
    return cells[chosen]


def load_map_server_yaml(path: str, data: dict) -> dict:
    """Validate a map_server YAML mapping; return its fields with the image path resolved.

    Returns:
        {'image': path, 'resolution': float, 'origin': (x, y), 'negate': bool,
         'occupied_thresh': float, 'free_thresh': float, 'mode': str}
    """
    def number(key, default=None):
        value = data.get(key, default)
        if value is None:
            raise MapError(f'map file {path!r}: missing {key!r}')
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value):
            raise MapError(f'map file {path!r}: {key} = {value!r} is not a finite number')
        return float(value)

    image = data.get('image')
    if not isinstance(image, str) or not image:
        raise MapError(f"map file {path!r}: 'image' must name the map image")
    image_path = os.path.join(os.path.dirname(os.path.abspath(path)), image)
    if not os.path.isfile(image_path):
        raise MapError(f'map file {path!r}: its image {image_path!r} does not exist')
    resolution = number('resolution')
    if resolution <= 0:
        raise MapError(f'map file {path!r}: resolution = {resolution!r}; expected metres per '
                       'pixel > 0')
    origin = data.get('origin')
    if not isinstance(origin, (list, tuple)) or len(origin) != 3 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in origin):
        raise MapError(f'map file {path!r}: origin = {origin!r}; expected [x, y, yaw]')
    if abs(origin[2]) > 1e-9:
        raise MapError(f'map file {path!r}: origin yaw {origin[2]} is not supported '
                       '(the game grid is axis-aligned with the map frame)')
    free_thresh, occupied_thresh = number('free_thresh', 0.25), number('occupied_thresh', 0.65)
    if not 0 <= free_thresh <= occupied_thresh <= 1:
        raise MapError(f'map file {path!r}: expected 0 <= free_thresh ({free_thresh}) <= '
                       f'occupied_thresh ({occupied_thresh}) <= 1')
    mode = data.get('mode', 'trinary')
    if mode not in MODES:
        raise MapError(f'map file {path!r}: mode {mode!r}; expected one of {list(MODES)}')
    negate = data.get('negate', 0)
    if negate not in (0, 1, True, False):
        raise MapError(f'map file {path!r}: negate = {negate!r}; expected 0 or 1')
    return {'image': image_path, 'resolution': resolution,
            'origin': (float(origin[0]), float(origin[1])), 'negate': bool(negate),
            'occupied_thresh': occupied_thresh, 'free_thresh': free_thresh, 'mode': mode}


def map_server_grid(path: str, data: dict, cell_size: float = 0.0):
    """(walls (X, Y) bool, resolution = cell size, origin (x, y)) of a map_server map.

    cell_size 0 keeps the image's resolution (one cell per pixel).
    """
    fields = load_map_server_yaml(path, data)
    value, alpha = read_image(fields['image'])
    if fields['mode'] == 'raw' and alpha is not None:
        alpha = None
    occupancy = occupancy_from_image(value, alpha, fields['mode'], fields['negate'])
    cell = cell_size or fields['resolution']
    try:
        walls = grid_walls(occupancy, fields['resolution'], cell, fields['free_thresh'])
    except MapError as exc:
        raise MapError(f'map file {path!r}: {exc}') from exc
    return walls, cell, fields['origin']
