"""Procedural facility maps: rooms, corridors, doorways, shelving aisles and open halls.

A map is named by a spec that `load_world` (core/world.py) accepts wherever a map name is::

    procedural/<seed>                       kind and size drawn from the seed
    procedural/<kind>/<seed>                size drawn from the seed
    procedural/<kind>/<W>x<H>/<seed>        all given

kinds: hall (an open hall with pillars), rooms (a grid of rooms, a doorway in every shared
wall), corridors (rooms on both sides of a corridor), aisles (a warehouse: shelving racks with
cross aisles). Sizes are drawn from W in [MIN_SIZE[0], MAX_SIZE[0]], H in [MIN_SIZE[1],
MAX_SIZE[1]]. The same spec gives the same map on every machine (numpy's PCG64 from the seed
and the kind). Every free cell of the largest connected region may hold objects; the rest
(a pocket behind pillars, say) is free but never holds one, so every object can be reached.

The training maps of the map-independent policy use seeds below HELD_OUT_SEEDS; its held-out
figures use seeds from HELD_OUT_SEEDS on.
"""

from __future__ import annotations

import numpy as np

KINDS = ('hall', 'rooms', 'corridors', 'aisles')
MIN_SIZE = (20, 12)
MAX_SIZE = (100, 60)
HELD_OUT_SEEDS = 1000
PREFIX = 'procedural'


class ProceduralMapError(ValueError):
    """A procedural map spec that cannot be read."""


def parse_spec(spec: str) -> tuple[str, tuple[int, int], int]:
    """'procedural/[kind/][WxH/]seed' -> (kind, (W, H), seed), drawing what is not given."""
    parts = spec.strip('/').split('/')
    usage = (f'map {spec!r}: expected procedural/<seed>, procedural/<kind>/<seed> or '
             f'procedural/<kind>/<W>x<H>/<seed> (kinds: {", ".join(KINDS)})')
    if parts[0] != PREFIX or not 2 <= len(parts) <= 4:
        raise ProceduralMapError(usage)
    try:
        seed = int(parts[-1])
    except ValueError:
        raise ProceduralMapError(usage) from None
    if seed < 0:
        raise ProceduralMapError(f'map {spec!r}: the seed must be >= 0')
    rng = np.random.default_rng([seed, 7])
    kind = parts[1] if len(parts) >= 3 else KINDS[int(rng.integers(len(KINDS)))]
    if kind not in KINDS:
        raise ProceduralMapError(f'map {spec!r}: unknown kind {kind!r}; expected one of '
                                 f'{", ".join(KINDS)}')
    if len(parts) == 4:
        try:
            width, height = (int(v) for v in parts[2].lower().split('x'))
        except ValueError:
            raise ProceduralMapError(usage) from None
        if not (MIN_SIZE[0] <= width <= 400 and MIN_SIZE[1] <= height <= 400):
            raise ProceduralMapError(f'map {spec!r}: size {width}x{height} out of range '
                                     f'(at least {MIN_SIZE[0]}x{MIN_SIZE[1]}, at most 400x400)')
    else:
        # log-uniform area, aspect between 1.2 and 2.2 (facility floors are wider than deep)
        area = np.exp(rng.uniform(np.log(MIN_SIZE[0] * MIN_SIZE[1]),
                                  np.log(MAX_SIZE[0] * MAX_SIZE[1])))
        aspect = rng.uniform(1.2, 2.2)
        width = int(np.clip(round(np.sqrt(area * aspect)), MIN_SIZE[0], MAX_SIZE[0]))
        height = int(np.clip(round(area / width), MIN_SIZE[1], MAX_SIZE[1]))
    return kind, (width, height), seed


def generate(kind: str, size: tuple[int, int], seed: int) -> np.ndarray:
    """Walls (W, H) bool of one procedural map, indexed [x, y]; the border is wall."""
    if kind not in KINDS:
        raise ProceduralMapError(f'unknown kind {kind!r}; expected one of {", ".join(KINDS)}')
    width, height = size
    rng = np.random.default_rng([seed, KINDS.index(kind), width, height])
    walls = np.zeros((width, height), dtype=bool)
    {'hall': _hall, 'rooms': _rooms, 'corridors': _corridors, 'aisles': _aisles}[kind](
        walls, rng)
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    return walls


# ---------------------------------------------------------------------------- the kinds

def _hall(walls: np.ndarray, rng: np.random.Generator) -> None:
    """An open hall with 2 x 2 pillars on a jittered lattice."""
    width, height = walls.shape
    step = int(rng.integers(6, 11))
    for x in range(step // 2, width - 2, step):
        for y in range(step // 2, height - 2, step):
            if rng.random() < 0.7:
                px = int(np.clip(x + rng.integers(-1, 2), 2, width - 4))
                py = int(np.clip(y + rng.integers(-1, 2), 2, height - 4))
                walls[px:px + 2, py:py + 2] = True


def _cuts(length: int, n_parts: int, rng: np.random.Generator, min_part: int) -> list[int]:
    """Wall positions splitting [0, length) into n_parts parts of at least min_part cells."""
    if n_parts <= 1:
        return []
    base = np.linspace(0, length - 1, n_parts + 1)[1:-1]
    jitter = rng.integers(-1, 2, size=len(base)) if length // n_parts > min_part + 2 else 0
    cuts = sorted(int(c) for c in np.round(base + jitter))
    return [c for c in cuts if min_part <= c <= length - 1 - min_part]


def _door(walls: np.ndarray, fixed_axis: int, at: int, lo: int, hi: int,
          rng: np.random.Generator, max_width: int = 3) -> None:
    """Open a doorway of 1 to max_width cells in the wall line (axis fixed_axis = at) between
    lo and hi (exclusive)."""
    if hi - lo < 2:
        return
    door = int(rng.integers(1, max_width + 1))
    start = int(rng.integers(lo + 1, max(lo + 2, hi - door)))
    end = min(hi, start + door)
    if fixed_axis == 0:
        walls[at, start:end] = False
    else:
        walls[start:end, at] = False


def _rooms(walls: np.ndarray, rng: np.random.Generator) -> None:
    """A grid of rooms (about 10 x 8 cells each); a doorway in every wall two rooms share."""
    width, height = walls.shape
    nx = max(1, min(6, width // int(rng.integers(9, 14))))
    ny = max(1, min(5, height // int(rng.integers(7, 11))))
    xs = [0] + _cuts(width, nx, rng, 4) + [width - 1]
    ys = [0] + _cuts(height, ny, rng, 4) + [height - 1]
    for x in xs[1:-1]:
        walls[x, :] = True
    for y in ys[1:-1]:
        walls[:, y] = True
    for i, x in enumerate(xs[1:-1], start=1):        # vertical walls: a door per room row
        for j in range(len(ys) - 1):
            _door(walls, 0, x, ys[j], ys[j + 1], rng)
    for j, y in enumerate(ys[1:-1], start=1):        # horizontal walls: a door per room column
        for i in range(len(xs) - 1):
            if rng.random() < 0.8 or len(xs) == 2:
                _door(walls, 1, y, xs[i], xs[i + 1], rng)
    # some rooms are merged into halls (a wall segment removed)
    for x in xs[1:-1]:
        if rng.random() < 0.25:
            j = int(rng.integers(len(ys) - 1))
            walls[x, ys[j] + 1:ys[j + 1]] = False


def _corridors(walls: np.ndarray, rng: np.random.Generator) -> None:
    """A corridor (2 to 4 cells wide) along the long axis, rooms on both sides with doors."""
    width, height = walls.shape
    transpose = height > width
    if transpose:
        walls = walls.T
        width, height = height, width
    corridor = int(rng.integers(2, 5))
    low = (height - corridor) // 2 + int(rng.integers(-2, 3))
    low = int(np.clip(low, 3, height - corridor - 4))
    high = low + corridor                     # corridor rows [low, high)
    walls[:, low - 1] = True
    walls[:, high] = True
    n_rooms = max(1, width // int(rng.integers(8, 14)))
    for side_lo, side_hi, wall_y in ((0, low - 1, low - 1), (high, height - 1, high)):
        cuts = [0] + _cuts(width, n_rooms, rng, 4) + [width - 1]
        for x in cuts[1:-1]:
            walls[x, side_lo:side_hi + 1] = True
        for i in range(len(cuts) - 1):
            _door(walls, 1, wall_y, cuts[i], cuts[i + 1], rng, max_width=2)
    # the corridor is open at both ends of the walls it runs between
    walls[:, low:high] = False
    walls[0, :] = walls[-1, :] = True


def _aisles(walls: np.ndarray, rng: np.random.Generator) -> None:
    """Shelving racks (1 to 2 cells deep) in rows, cut by one or two cross aisles."""
    width, height = walls.shape
    vertical = rng.random() < 0.5
    if vertical:
        walls = walls.T
        width, height = height, width
    rack = int(rng.integers(1, 3))
    gap = int(rng.integers(2, 4))
    margin = int(rng.integers(2, 4))
    n_cross = int(rng.integers(1, 3))
    cross = [int(c) for c in np.linspace(0, width, n_cross + 2)[1:-1]]
    cross_width = int(rng.integers(2, 4))
    y = margin + 1
    while y + rack < height - margin - 1:
        walls[margin + 1:width - margin - 1, y:y + rack] = True
        for c in cross:
            walls[c - cross_width // 2:c - cross_width // 2 + cross_width, y:y + rack] = False
        y += rack + gap
    # a loading area: the racks of one end stop short
    if rng.random() < 0.5:
        depth = int(rng.integers(3, max(4, width // 6)))
        walls[width - margin - 1 - depth:width - margin - 1, :] = False
