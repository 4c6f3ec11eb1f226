"""The static world: walls, the area where objects may appear, and the agents' start cells.

Maps live in config/maps/<name>.yaml as ASCII rows a person can edit (a nav2 map_server YAML
with an `image` is read by core/maps.py at a chosen cell size instead)::

    name: central_room
    start_cells: [[22, 14], [26, 14], ...]   # agent i starts at start_cells[i], [x, y]
    rows:                                    # top row (y = height - 1) first; column k is x = k
      - '#########'
      - '#..._...#'

'#' is a wall, '.' a free cell where objects may appear, '_' a free cell without objects.
Every array here is indexed [x, y] with shape (X, Y) = (width, height).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import os

import numpy as np

from sfda_ros.core import maps, procedural
from sfda_ros.core.data_files import load_data_yaml

WALL, OBJECT_CELL, FREE_CELL = '#', '.', '_'


class WorldError(ValueError):
    """A map file or map description is malformed."""


@dataclass(frozen=True, eq=False)
class World:
    """A grid map. `walls` and `object_area` are (X, Y) bool; `start_cells` is (S, 2) [x, y].

    `resolution` (metres per cell) and `origin` (map-frame x, y of the corner of cell (0, 0))
    place it in the world: 1.0 and (0, 0) for ASCII maps, the map's for map_server maps
    (`from_map_server`).
    """

    name: str
    walls: np.ndarray
    object_area: np.ndarray
    start_cells: np.ndarray
    resolution: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)
    from_map_server: bool = False

    @property
    def shape(self) -> tuple[int, int]:
        """(X, Y) = (G_X, G_Y)."""
        return self.walls.shape

    @property
    def width(self) -> int:
        """G_X, cells along x."""
        return self.walls.shape[0]

    @property
    def height(self) -> int:
        """G_Y, cells along y."""
        return self.walls.shape[1]

    @classmethod
    def from_ascii(cls, rows: list[str], start_cells, name: str = 'map') -> 'World':
        """Build a world from ASCII rows (top row first) and [x, y] start cells; validate it."""
        if not isinstance(rows, (list, tuple)) or not rows or not all(
                isinstance(r, str) for r in rows):
            raise WorldError(f'map {name!r}: rows must be a non-empty list of strings')
        widths = {len(r) for r in rows}
        if len(widths) != 1:
            raise WorldError(f'map {name!r}: rows have different lengths {sorted(widths)}')
        bad = sorted({c for r in rows for c in r} - {WALL, OBJECT_CELL, FREE_CELL})
        if bad:
            raise WorldError(f'map {name!r}: unknown cell character(s) {bad}; expected '
                             f"'{WALL}' wall, '{OBJECT_CELL}' object cell, '{FREE_CELL}' free")
        grid = np.array([list(r) for r in reversed(rows)]).T  # (X, Y), y = 0 at the bottom
        walls = grid == WALL
        object_area = grid == OBJECT_CELL
        try:
            starts = np.asarray(start_cells, dtype=np.int64).reshape(-1, 2)
        except (TypeError, ValueError) as exc:
            raise WorldError(f'map {name!r}: start_cells must be a list of [x, y] pairs, '
                             f'got {start_cells!r}') from exc
        if len(starts) == 0:
            raise WorldError(f'map {name!r}: needs at least one start cell')
        for x, y in starts:
            if not (0 <= x < walls.shape[0] and 0 <= y < walls.shape[1]):
                raise WorldError(f'map {name!r}: start cell [{x}, {y}] is outside the '
                                 f'{walls.shape[0]} x {walls.shape[1]} map')
            if walls[x, y]:
                raise WorldError(f'map {name!r}: start cell [{x}, {y}] is a wall')
        if len({(int(x), int(y)) for x, y in starts}) != len(starts):
            raise WorldError(f'map {name!r}: start cells repeat: {starts.tolist()}')
        for array in (walls, object_area, starts):
            array.setflags(write=False)
        return cls(name=name, walls=walls, object_area=object_area, start_cells=starts)

    def to_ascii(self) -> list[str]:
        """Inverse of from_ascii: rows, top row first."""
        chars = np.where(self.walls, WALL, np.where(self.object_area, OBJECT_CELL, FREE_CELL))
        return [''.join(chars[:, y]) for y in range(self.height - 1, -1, -1)]


def load_world(name_or_path: str = 'central_room', cell_size: float = 0.0) -> World:
    """Load config/maps/<name>.yaml (or a map file path) into a validated World.

    A map_server YAML (it has `image`) is tiled with cells of `cell_size` metres (0: one cell
    per pixel); every free cell may hold objects and the start cells are spread over the
    largest free region (core/maps.py). ASCII maps have fixed cells: cell_size must be 0.
    'procedural/...' names a generated facility map (core/procedural.py).
    """
    if name_or_path.startswith(procedural.PREFIX + '/'):
        return procedural_world(name_or_path)
    path, data = load_data_yaml(name_or_path, 'maps', WorldError, 'map')
    name = os.path.splitext(os.path.basename(path))[0]
    if isinstance(data, dict) and 'image' in data:
        try:
            walls, resolution, origin = maps.map_server_grid(path, data, cell_size)
            starts = maps.spread_start_cells(walls)
        except maps.MapError as exc:
            raise WorldError(str(exc)) from exc
        chars = np.where(walls, WALL, OBJECT_CELL)
        rows = [''.join(chars[:, y]) for y in range(walls.shape[1] - 1, -1, -1)]
        world = World.from_ascii(rows, starts, name=name)
        return dataclasses.replace(world, resolution=resolution, origin=origin,
                                   from_map_server=True)
    if not isinstance(data, dict) or 'rows' not in data or 'start_cells' not in data:
        raise WorldError(f"map file {path!r} must be a mapping with 'rows' and 'start_cells' "
                         "(an ASCII map) or 'image' (a map_server map)")
    if cell_size:
        raise WorldError(f'map file {path!r} is an ASCII map with fixed cells; cell_size '
                         f'({cell_size}) applies to map_server maps only')
    name = str(data.get('name', name))
    return World.from_ascii(data['rows'], data['start_cells'], name=name)


def procedural_world(spec: str) -> World:
    """The World of a procedural map spec (core/procedural.py): objects may appear on every
    cell of the largest connected free region, the start cells are spread over it."""
    try:
        kind, size, seed = procedural.parse_spec(spec)
    except procedural.ProceduralMapError as exc:
        raise WorldError(str(exc)) from exc
    walls = procedural.generate(kind, size, seed)
    region = maps.largest_region(walls)
    starts = maps.spread_start_cells(walls)
    chars = np.where(walls, WALL, np.where(region, OBJECT_CELL, FREE_CELL))
    rows = [''.join(chars[:, y]) for y in range(walls.shape[1] - 1, -1, -1)]
    return World.from_ascii(rows, starts, name=spec)
