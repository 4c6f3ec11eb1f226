"""Destination channels (DC), aggregated DCs (ADC) and DC scenarios.

A DC is a binary (X, Y) grid indexed [x, y]: 1 where its agent should work (paper §III-E).
The training set is {entire, half0, half1, half2, half3} with half0 = left (x < X // 2),
half1 = right, half2 = lower (y < Y // 2), half3 = upper (the one reading consistent with every
statement of the paper). The ADC of agent i is the sum of every other agent's DC (paper eq. 1):
one matrix whatever N is.

Scenarios (config/scenarios/*.yaml) name a DC per agent for one or more cases::

    name: exp2
    cases:
      - name: exp2
        dcs: [entire, half0, half1, half2]      # or {rect: [x0, y0, x1, y1]}, {image: a.pgm}
    random_dcs: [entire, half0, half1, half2, half3]   # optional: draw per episode instead
"""

from __future__ import annotations

from dataclasses import dataclass
import os

import numpy as np

from sfda_ros.core.data_files import load_data_yaml
from sfda_ros.core.maps import load_map_server_yaml, MapError, read_image

TRAINING_DCS = ('entire', 'half0', 'half1', 'half2', 'half3')
# Quadrants (not in the paper's training set): quad0 = lower left, quad1 = lower right,
# quad2 = upper left, quad3 = upper right, split where the halves split.
QUADRANT_DCS = ('quad0', 'quad1', 'quad2', 'quad3')
DC_ALIASES = {'left': 'half0', 'right': 'half1', 'lower': 'half2', 'upper': 'half3',
              'all': 'entire', 'lower_left': 'quad0', 'lower_right': 'quad1',
              'upper_left': 'quad2', 'upper_right': 'quad3'}
DC_NAMES = TRAINING_DCS + QUADRANT_DCS + tuple(DC_ALIASES) + ('none',)


class DCError(ValueError):
    """A DC, a DC specification or a scenario is malformed."""


def named_dc(name: str, shape: tuple[int, int]) -> np.ndarray:
    """The named DC on a (X, Y) map: entire, half0..3 (or left/right/lower/upper),
    quad0..3 (or lower_left/lower_right/upper_left/upper_right), none."""
    x_size, y_size = shape
    dc = np.zeros(shape, dtype=bool)
    canonical = DC_ALIASES.get(name, name)
    if canonical == 'entire':
        dc[:] = True
    elif canonical == 'half0':
        dc[:x_size // 2, :] = True
    elif canonical == 'half1':
        dc[x_size // 2:, :] = True
    elif canonical == 'half2':
        dc[:, :y_size // 2] = True
    elif canonical == 'half3':
        dc[:, y_size // 2:] = True
    elif canonical in QUADRANT_DCS:
        k = QUADRANT_DCS.index(canonical)
        xs = slice(0, x_size // 2) if k % 2 == 0 else slice(x_size // 2, None)
        ys = slice(0, y_size // 2) if k < 2 else slice(y_size // 2, None)
        dc[xs, ys] = True
    elif canonical != 'none':
        raise DCError(f'unknown DC name {name!r}; expected one of {list(DC_NAMES)}')
    return dc


def rect_dc(shape: tuple[int, int], x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    """A DC that is 1 on the rectangle [x0, x1] x [y0, y1] (inclusive, clipped to the map)."""
    values = (x0, y0, x1, y1)
    if not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in values):
        raise DCError(f'rectangle {list(values)}: corners must be integers')
    if x0 > x1 or y0 > y1:
        raise DCError(f'rectangle {list(values)}: expected x0 <= x1 and y0 <= y1')
    if x1 < 0 or y1 < 0 or x0 >= shape[0] or y0 >= shape[1]:
        raise DCError(f'rectangle {list(values)} lies outside the {shape[0]} x {shape[1]} map')
    dc = np.zeros(shape, dtype=bool)
    dc[max(x0, 0):x1 + 1, max(y0, 0):y1 + 1] = True
    return dc


def image_dc(path: str, shape: tuple[int, int]) -> np.ndarray:
    """A DC from an image the size of the map (PGM, PNG, any format Pillow reads): dark pixels
    (mean of the colour channels < 50 %) are in the DC.

    Dark = in DC follows map_server, where dark means occupied (100): a DC grid is 100 in the DC.
    The image's top row is the map's top row (y = Y - 1), as in map_server.
    """
    try:
        value, _alpha = read_image(path)
    except MapError as exc:
        raise DCError(str(exc).replace('map image', 'image')) from exc
    if value.shape != (shape[1], shape[0]):
        raise DCError(f'image {path!r} is {value.shape[1]} x {value.shape[0]} pixels; the map '
                      f'is {shape[0]} x {shape[1]} cells')
    return _dark_cells(value)


def _dark_cells(value: np.ndarray) -> np.ndarray:
    """Image pixels (H, W) 0..255, row 0 at the top -> (W, H) bool indexed [x, y] (y up):
    True where the pixel is dark (< 50 %), i.e. in the DC."""
    return (value / 255.0 < 0.5)[::-1].T.copy()


# World-coordinate DCs (a grid of another resolution / origin, or a polygon in metres) are
# sampled onto the game grid: SAMPLES x SAMPLES points evenly inside each game cell, and the
# cell is in the DC when at least half of them are (so a cell goes in when the DC covers at
# least about half of its area).
SAMPLES = 4


def cell_sample_points(shape: tuple[int, int], resolution: float,
                       origin: tuple[float, float]) -> np.ndarray:
    """(X, Y, SAMPLES ** 2, 2) map-frame [x, y] sample points of every game cell."""
    offsets = (np.arange(SAMPLES) + 0.5) / SAMPLES
    sub_x, sub_y = np.meshgrid(offsets, offsets, indexing='ij')
    sub = np.stack([sub_x.ravel(), sub_y.ravel()], axis=-1)                # (S*S, 2)
    cells = np.stack(np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing='ij'),
                     axis=-1)                                             # (X, Y, 2)
    return (cells[:, :, None, :] + sub) * resolution + np.asarray(origin, dtype=np.float64)


def _majority(inside: np.ndarray) -> np.ndarray:
    """(X, Y, S*S) bool -> (X, Y) bool: at least half of a cell's samples are inside."""
    return inside.sum(axis=-1) * 2 >= inside.shape[-1]


def resample_dc(dc_grid: np.ndarray, dc_resolution: float, dc_origin: tuple[float, float],
                shape: tuple[int, int], resolution: float,
                origin: tuple[float, float]) -> np.ndarray:
    """A DC drawn on another grid, onto the game grid (rule above).

    Args:
        dc_grid: (W, H) bool, indexed [x, y], cell (0, 0) with its corner at dc_origin.
        dc_resolution: metres per DC cell; shape / resolution / origin: the game grid's.
    Returns:
        (X, Y) bool. Samples outside the DC grid count as outside the DC.
    """
    if not (np.isfinite(dc_resolution) and dc_resolution > 0):
        raise DCError(f'DC resolution {dc_resolution!r}: expected metres per cell > 0')
    points = cell_sample_points(shape, resolution, origin)
    index = np.floor((points - np.asarray(dc_origin)) / dc_resolution).astype(np.int64)
    width, height = dc_grid.shape
    valid = (index[..., 0] >= 0) & (index[..., 0] < width) & (index[..., 1] >= 0) & \
        (index[..., 1] < height)
    ix, iy = np.clip(index[..., 0], 0, width - 1), np.clip(index[..., 1], 0, height - 1)
    return _majority(valid & dc_grid[ix, iy])


def parse_polygon(points) -> np.ndarray:
    """(P, 2) float vertices from ['x1,y1', 'x2,y2', ...] or [[x1, y1], ...] (P >= 3)."""
    vertices = []
    for point in points:
        try:
            xy = [float(v) for v in (point.split(',') if isinstance(point, str) else point)]
        except (TypeError, ValueError) as exc:
            raise DCError(f'polygon vertex {point!r}: expected x,y in metres') from exc
        if len(xy) != 2 or not all(np.isfinite(xy)):
            raise DCError(f'polygon vertex {point!r}: expected two finite numbers x,y')
        vertices.append(xy)
    if len(vertices) < 3:
        raise DCError(f'a polygon needs at least 3 vertices, got {len(vertices)}')
    return np.asarray(vertices, dtype=np.float64)


def polygon_dc(vertices, shape: tuple[int, int], resolution: float,
               origin: tuple[float, float]) -> np.ndarray:
    """The DC of a map-frame polygon (metres; even-odd rule), on the game grid (rule above).

    Raises DCError when the polygon covers no cell of the map.
    """
    poly = parse_polygon(vertices)
    points = cell_sample_points(shape, resolution, origin)
    px, py = points[..., 0, None], points[..., 1, None]                   # (X, Y, S*S, 1)
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = (y0 > py) != (y1 > py)
    with np.errstate(divide='ignore', invalid='ignore'):
        x_at = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    inside = (crosses & (px < x_at)).sum(axis=-1) % 2 == 1
    dc = _majority(inside)
    if not dc.any():
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        extent = np.asarray(shape) * resolution
        raise DCError(f'polygon spanning x [{lo[0]:g}, {hi[0]:g}], y [{lo[1]:g}, {hi[1]:g}] m '
                      f'covers no cell of the map by half or more (the map spans x '
                      f'[{origin[0]:g}, {origin[0] + extent[0]:g}]'
                      f', y [{origin[1]:g}, {origin[1] + extent[1]:g}] m)')
    return dc


def world_image_dc(yaml_path: str, shape: tuple[int, int], resolution: float,
                   origin: tuple[float, float]) -> np.ndarray:
    """A DC drawn as an image on another grid, e.g. over the 0.05 m facility map: a map_server
    style YAML (image, resolution, origin) whose dark pixels (< 50 %) are in the DC, resampled
    onto the game grid (shape, resolution, origin) by the rule of resample_dc."""
    path, data = load_data_yaml(yaml_path, 'maps', DCError, 'DC image')
    try:
        fields = load_map_server_yaml(path, data if isinstance(data, dict) else {})
        value, _alpha = read_image(fields['image'])
    except MapError as exc:
        raise DCError(f'DC image file {path!r}: {exc}') from exc
    dark = _dark_cells(value)
    dc = resample_dc(dark, fields['resolution'], fields['origin'], shape, resolution, origin)
    if dark.any() and not dc.any():
        raise DCError(f'DC image file {path!r} covers no cell of the map')
    return dc


def validate_dc(array, shape: tuple[int, int]) -> np.ndarray:
    """Check a DC: shape (X, Y) and only 0/1 (or bool) values; return it as (X, Y) bool."""
    dc = np.asarray(array)
    if dc.shape != tuple(shape):
        raise DCError(f'DC has shape {dc.shape}; expected {tuple(shape)} (X, Y)')
    if dc.dtype == bool:
        return dc.copy()
    if not np.issubdtype(dc.dtype, np.number):
        raise DCError(f'DC has dtype {dc.dtype}; expected 0/1 numbers')
    bad = ~np.isin(dc, (0, 1))
    if bad.any():
        values = np.unique(dc[bad])[:5].tolist()
        raise DCError(f'DC must be binary (0/1); found {int(bad.sum())} cell(s) with values '
                      f'such as {values}')
    return dc.astype(bool)


def dc_from_spec(spec, shape: tuple[int, int], base_dir: str = '.') -> np.ndarray:
    """A DC from a name, {'rect': [x0, y0, x1, y1]}, {'image': path} or a nested 0/1 list."""
    if isinstance(spec, str):
        return named_dc(spec, shape)
    if isinstance(spec, dict):
        if set(spec) == {'rect'}:
            corners = spec['rect']
            if not isinstance(corners, (list, tuple)) or len(corners) != 4:
                raise DCError(f'rect {corners!r}: expected [x0, y0, x1, y1]')
            return rect_dc(shape, *corners)
        if set(spec) == {'image'}:
            return image_dc(os.path.join(base_dir, str(spec['image'])), shape)
        raise DCError(f'DC spec {spec!r}: expected a name, {{rect: [...]}} or {{image: path}}')
    if isinstance(spec, (list, tuple, np.ndarray)):
        return validate_dc(spec, shape)
    raise DCError(f'DC spec {spec!r}: expected a name, {{rect: [...]}}, {{image: path}} or a '
                  f'grid')


def aggregate_adc(dcs: np.ndarray) -> np.ndarray:
    """ADC_i = sum over j != i of DC_j (paper eq. 1).

    Args:
        dcs: (..., N, X, Y) bool or 0/1.
    Returns:
        (..., N, X, Y) float32, values in 0..N-1.
    """
    dcs = np.asarray(dcs, dtype=np.float32)
    if dcs.ndim < 3:
        raise DCError(f'expected DCs of shape (..., N, X, Y), got {dcs.shape}')
    return dcs.sum(axis=-3, keepdims=True) - dcs


@dataclass(frozen=True, eq=False)
class ScheduledDCs:
    """From state `step` of an episode on, the assignment is `dcs` (N, X, Y) bool."""

    step: int
    dcs: np.ndarray
    dc_names: tuple


@dataclass(frozen=True, eq=False)
class ScenarioCase:
    """One DC assignment: `dcs` is (N, X, Y) bool; `dc_names` says how each was given.

    `schedule`: re-assignments during every episode, ScheduledDCs sorted by step (>= 1).
    """

    name: str
    dcs: np.ndarray
    dc_names: tuple
    schedule: tuple = ()

    def assignment_at(self, step: int) -> tuple[np.ndarray, tuple]:
        """(dcs (N, X, Y), dc_names) in force at state `step` of an episode."""
        dcs, names = self.dcs, self.dc_names
        for change in self.schedule:
            if change.step > step:
                break
            dcs, names = change.dcs, change.dc_names
        return dcs, names


@dataclass(frozen=True, eq=False)
class Scenario:
    """Named DC cases, or a per-episode random draw from `random_dcs`."""

    name: str
    cases: tuple
    random_dcs: tuple | None = None

    def draw(self, rng: np.random.Generator, shape: tuple[int, int], n_agents: int) -> \
            ScenarioCase:
        """A case drawn at random: each agent gets one of `random_dcs` (training-like)."""
        if not self.random_dcs:
            raise DCError(f'scenario {self.name!r} has no random_dcs to draw from')
        names = tuple(self.random_dcs[k] for k in rng.integers(len(self.random_dcs),
                                                               size=n_agents))
        return ScenarioCase('random', np.stack([named_dc(n, shape) for n in names]), names)


def reassigns_during_play(name_or_path: str) -> bool:
    """True if a scenario changes DCs between or during episodes by itself: a random draw per
    episode, or a case with a schedule (the sim should then wait for the DCs of each new
    episode: episode_dcs). False for a file that does not load (its users report why)."""
    try:
        _, data = load_data_yaml(name_or_path, 'scenarios', DCError, 'scenario')
    except DCError:
        return False
    if not isinstance(data, dict):
        return False
    cases = data.get('cases') or []
    return not cases or any(isinstance(c, dict) and c.get('schedule') for c in cases)


def _assignment(specs, shape, n_agents: int, base_dir: str, where: str):
    """(dcs (N, X, Y) bool, dc_names) of a list of N DC specs, or DCError naming `where`."""
    if not isinstance(specs, list) or len(specs) != n_agents:
        raise DCError(f'{where} gives {len(specs) if isinstance(specs, list) else specs!r} DCs '
                      f'for {n_agents} agents')
    try:
        dcs = np.stack([dc_from_spec(s, shape, base_dir) for s in specs])
    except DCError as exc:
        raise DCError(f'{where}: {exc}') from exc
    return dcs, tuple(s if isinstance(s, str) else 'custom' for s in specs)


def load_scenario(name_or_path: str, shape: tuple[int, int], n_agents: int) -> Scenario:
    """Load config/scenarios/<name>.yaml (or a path) for a (X, Y) map and N agents."""
    path, data = load_data_yaml(name_or_path, 'scenarios', DCError, 'scenario')
    if not isinstance(data, dict):
        raise DCError(f'scenario file {path!r} must be a mapping with cases and/or random_dcs')
    unknown = set(data) - {'name', 'description', 'cases', 'random_dcs'}
    if unknown:
        raise DCError(f'scenario file {path!r}: unknown key(s) {sorted(unknown)}')
    name = str(data.get('name', os.path.splitext(os.path.basename(path))[0]))
    base_dir = os.path.dirname(os.path.abspath(path))
    cases = []
    for k, case in enumerate(data.get('cases') or []):
        if not isinstance(case, dict) or 'dcs' not in case:
            raise DCError(f'scenario {path!r}: case {k} must be a mapping with dcs')
        where = f'scenario {path!r}, case {case.get("name", k)!r}'
        unknown = set(case) - {'name', 'dcs', 'schedule'}
        if unknown:
            raise DCError(f'{where}: unknown key(s) {sorted(unknown)}')
        dcs, dc_names = _assignment(case['dcs'], shape, n_agents, base_dir, where)
        schedule = []
        for entry in case.get('schedule') or []:
            if not isinstance(entry, dict) or set(entry) != {'step', 'dcs'}:
                raise DCError(f'{where}: a schedule entry must be a mapping with step and dcs, '
                              f'got {entry!r}')
            step = entry['step']
            previous = schedule[-1].step if schedule else 0
            if isinstance(step, bool) or not isinstance(step, int) or step <= previous:
                raise DCError(f'{where}: schedule steps must be integers >= 1 in increasing '
                              f'order, got {step!r} after {previous}')
            schedule.append(ScheduledDCs(step, *_assignment(
                entry['dcs'], shape, n_agents, base_dir, f'{where}, step {step}')))
        cases.append(ScenarioCase(str(case.get('name', f'case{k}')), dcs, dc_names,
                                  tuple(schedule)))
    random_dcs = data.get('random_dcs')
    if random_dcs is not None:
        if not isinstance(random_dcs, list) or not random_dcs:
            raise DCError(f'scenario {path!r}: random_dcs must be a non-empty list of names')
        for dc_name in random_dcs:
            named_dc(dc_name, shape)  # raises on an unknown name
        random_dcs = tuple(random_dcs)
    if not cases and not random_dcs:
        raise DCError(f'scenario {path!r} has neither cases nor random_dcs')
    return Scenario(name=name, cases=tuple(cases), random_dcs=random_dcs)
