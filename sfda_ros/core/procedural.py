"""Procedural facility maps: rooms, corridors, doorways, shelving aisles and open halls.

A map is named by a spec that `load_world` (core/world.py) accepts wherever a map name is::

    procedural/<seed>                       kind (one of DRAWN_KINDS) and size drawn
    procedural/<kind>/<seed>                size drawn from the seed
    procedural/<kind>/<W>x<H>/<seed>        all given

kinds: hall (an open hall with pillars), rooms (a grid of rooms, a doorway in every shared
wall), corridors (rooms on both sides of a corridor), aisles (a warehouse: shelving racks with
cross aisles), mixed (a floor split into two to four zones of the other kinds, joined by
doorways: offices beside a hall beside racks, as real facilities are). `procedural/<seed>`
draws one of DRAWN_KINDS, the four single kinds, so that every name keeps the map it had
before `mixed` was added (the held-out figures are measured on such names); a mixed map is
named with its kind. Sizes are drawn from W in [MIN_SIZE[0], MAX_SIZE[0]], H in [MIN_SIZE[1],
MAX_SIZE[1]]. The same spec gives the same map on every machine (numpy's PCG64 from the seed
and the kind). Every free cell of the largest connected region may hold objects; the rest
(a pocket behind pillars, say) is free but never holds one, so every object can be reached.

The training maps of the map-independent policy use seeds below HELD_OUT_SEEDS; its held-out
figures use seeds from HELD_OUT_SEEDS on.
"""

from __future__ import annotations

import numpy as np

from sfda_ros.core import maps

KINDS = ('hall', 'rooms', 'corridors', 'aisles', 'mixed')
DRAWN_KINDS = KINDS[:4]
"""The kinds `procedural/<seed>` draws from (mixed is named explicitly; module docstring)."""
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
    kind = parts[1] if len(parts) >= 3 else DRAWN_KINDS[int(rng.integers(len(DRAWN_KINDS)))]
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
    _FILL[kind](walls, rng)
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


MIN_ZONE = 12
"""The least width and height (cells, walls included) of a zone of a mixed map."""


def zones(shape: tuple[int, int], rng: np.random.Generator):
    """The zones of a mixed map of shape (W, H): ([(x0, x1, y0, y1)], [(axis, at, lo, hi)]).

    Zones span [x0, x1) x [y0, y1); neighbours share their border line, the cut (the wall
    line axis = at, from lo to hi exclusive). The floor is cut across its longer side, where
    both parts keep at least MIN_ZONE cells; a part is cut again with probability 0.5 while one
    has room, up to four zones (one zone where even the first cut has no room).
    """
    parts = [(0, shape[0], 0, shape[1])]
    cuts = []
    while len(parts) < 4:
        splittable = [i for i, (x0, x1, y0, y1) in enumerate(parts)
                      if max(x1 - x0, y1 - y0) >= 2 * MIN_ZONE - 1]
        if not splittable or (cuts and rng.random() < 0.5):
            break
        x0, x1, y0, y1 = parts.pop(splittable[int(rng.integers(len(splittable)))])
        axis = 0 if x1 - x0 >= y1 - y0 else 1
        lo, hi = (x0, x1) if axis == 0 else (y0, y1)
        at = int(rng.integers(lo + MIN_ZONE - 1, hi - MIN_ZONE + 1))
        if axis == 0:
            parts += [(x0, at + 1, y0, y1), (at, x1, y0, y1)]
            cuts.append((0, at, y0, y1))
        else:
            parts += [(x0, x1, y0, at + 1), (x0, x1, at, y1)]
            cuts.append((1, at, x0, x1))
    return parts, cuts


def _mixed(walls: np.ndarray, rng: np.random.Generator) -> None:
    """Two to four zones (zones()), each drawn as one of the single kinds inside its own
    border, then one to three doorways of 1 to 3 cells in every cut where both sides are
    floor, and the floor joined into one region (_join_regions)."""
    parts, cuts = zones(walls.shape, rng)
    kinds = DRAWN_KINDS
    for x0, x1, y0, y1 in parts:
        zone = walls[x0:x1, y0:y1]
        _FILL[kinds[int(rng.integers(len(kinds)))]](zone, rng)
        zone[0, :] = zone[-1, :] = zone[:, 0] = zone[:, -1] = True
    for axis, at, lo, hi in cuts:
        line = walls[at, :] if axis == 0 else walls[:, at]
        before = walls[at - 1, :] if axis == 0 else walls[:, at - 1]
        after = walls[at + 1, :] if axis == 0 else walls[:, at + 1]
        open_sides = ~before & ~after
        open_sides[:lo + 1] = open_sides[hi - 1:] = False
        places = np.flatnonzero(open_sides)
        if not len(places):                     # no floor faces floor: carve one doorway
            mid = (lo + hi) // 2
            line[mid] = before[mid] = after[mid] = False
            continue
        for start in rng.choice(places, size=min(len(places), int(rng.integers(1, 4))),
                                replace=False):
            width = int(rng.integers(1, 4))
            span = slice(start, start + width)
            line[span] = line[span] & ~open_sides[span]
    _join_regions(walls, rng)


def _join_regions(walls: np.ndarray, rng: np.random.Generator, max_doors: int = 64) -> None:
    """Open single wall cells, one at a time, between the largest free region and another one
    until the floor is one region (a zone of rooms may draw a wall without a doorway, 4 % of
    its walls; the single kinds keep that, their maps stay as they were)."""
    for _ in range(max_doors):
        labels, count = maps.region_labels(~walls)
        if count <= 1:
            return
        main = int(np.argmax(np.bincount(labels.ravel(), minlength=count + 1)[1:])) + 1
        inner = labels[1:-1, 1:-1]
        around = np.stack([labels[:-2, 1:-1], labels[2:, 1:-1],
                           labels[1:-1, :-2], labels[1:-1, 2:]])        # (4, X-2, Y-2)
        touches_main = (around == main).any(0)
        touches_other = ((around != main) & (around > 0)).any(0)
        doors = np.argwhere(walls[1:-1, 1:-1] & (inner == 0) & touches_main & touches_other)
        if not len(doors):
            return
        x, y = doors[int(rng.integers(len(doors)))] + 1
        walls[x, y] = False


_FILL = {'hall': _hall, 'rooms': _rooms, 'corridors': _corridors, 'aisles': _aisles,
         'mixed': _mixed}
