"""The DC guard: an execution-time option that keeps an instructed agent in its DC.

Beyond the paper (its agents act purely greedy). A learned policy obeys a DC only as far as it
learned to; on small or unusual shapes it leaves them (docs/REPRODUCTION.md). On a fleet the
area a manager draws may be a hard constraint, so the guard makes it one:

- an agent inside its DC may not step onto a free cell outside it (nor push into a wall);
- an agent outside its DC may only take moves that bring it closer to the DC (shortest-path
  distance over free cells), so it goes there by a shortest path, its network choosing which;
- an agent whose DC is `entire`, or that cannot reach its DC, is not constrained.

"Its DC" is the DC's free cells joined by shortest paths where walls split it into pieces
(`connected_area`: a quadrant across rooms and corridors), so that an agent can pass from one
piece to the next instead of working the first it reaches all episode.

The gap guard (`guard_areas(gap_guard=True)`) holds an uninstructed agent (DC `entire`) the
same way to the open area: the free cells no other agent's DC covers (its ADC is 0 there), when
that area is at least `min_gap_share` of the free cells. It makes "fill what the others leave
open", which the sfDA7 network learns only in part, a rule.

Among the allowed moves the network's own quantile means decide. With the loop guard
(core.loops) the rules apply in the order: no repeated blocked move and no step back in a
2-cycle, then the DC guard, then no move onto the last cells (`loop_memory`); a rule that would
leave no move is dropped for that decision (core.loops.layered_avoid), so two agents blocking
each other at a DC's edge cannot wedge each other.
"""

from __future__ import annotations

from collections import deque, OrderedDict

import numpy as np

from sfda_ros.core.game import ACTION_DELTAS
from sfda_ros.core.maps import region_labels

UNREACHABLE = np.iinfo(np.int32).max
CACHE_SIZE = 256
MIN_GAP_SHARE = 0.05        # a smaller open area does not pull a free agent in


def guard_areas(dcs: np.ndarray, adcs: np.ndarray, walls: np.ndarray, dc_guard: bool = True,
                gap_guard: bool = False, min_gap_share: float = MIN_GAP_SHARE) -> np.ndarray:
    """(..., X, Y) bool: the area DCGuard.avoid holds each agent to (all True: no constraint).

    dcs, adcs: (..., X, Y) the agents' DCs and ADCs; walls: (X, Y) bool.
    dc_guard: an instructed agent (a DC other than `entire`) is held to its DC.
    gap_guard: an uninstructed agent is held to the free cells where its ADC is 0, when they
    are at least min_gap_share of the map's free cells (and not all of them).
    """
    dcs = np.asarray(dcs, dtype=bool)
    walls = np.asarray(walls, dtype=bool)
    entire = (dcs | walls).all(axis=(-2, -1))                              # (...,)
    areas = np.where(entire[..., None, None] | (not dc_guard), True, dcs)
    if gap_guard:
        open_area = (np.asarray(adcs) <= 0) & ~walls                       # (..., X, Y)
        share = open_area.sum(axis=(-2, -1)) / max(int((~walls).sum()), 1)
        gap = entire & (share >= min_gap_share) & (share < 1.0)
        areas = np.where(gap[..., None, None], open_area, areas)
    return areas


def distance_to_dc(walls: np.ndarray, dc: np.ndarray) -> np.ndarray:
    """(X, Y) int32 shortest-path steps over free cells from each cell to the nearest free DC
    cell (0 inside; UNREACHABLE from walls and cells that cannot reach it)."""
    dist = np.full(walls.shape, UNREACHABLE, dtype=np.int32)
    sources = np.argwhere(dc & ~walls)
    dist[tuple(sources.T)] = 0
    queue = deque(map(tuple, sources))
    width, height = walls.shape
    while queue:
        x, y = queue.popleft()
        step = dist[x, y] + 1
        for dx, dy in ACTION_DELTAS:
            nx, ny = x + dx, y + dy
            if 0 <= nx < width and 0 <= ny < height and not walls[nx, ny] and \
                    dist[nx, ny] == UNREACHABLE:
                dist[nx, ny] = step
                queue.append((nx, ny))
    return dist


def _nearest_piece(joined: np.ndarray, labels: np.ndarray, walls: np.ndarray):
    """A shortest path over free cells from `joined` (X, Y) bool to the nearest cell of
    another piece (labels > 0 outside `joined`): (that cell, the path's cells between), or
    (None, []) when no other piece is reachable."""
    parent = {}
    queue = deque(map(tuple, np.argwhere(joined)))
    seen = joined.copy()
    width, height = walls.shape
    while queue:
        x, y = queue.popleft()
        for dx, dy in ACTION_DELTAS:
            nx, ny = x + dx, y + dy
            if 0 <= nx < width and 0 <= ny < height and not walls[nx, ny] and \
                    not seen[nx, ny]:
                seen[nx, ny] = True
                parent[(nx, ny)] = (x, y)
                if labels[nx, ny]:
                    path, cell = [], (x, y)
                    while not joined[cell]:
                        path.append(cell)
                        cell = parent[cell]
                    return (nx, ny), path
                queue.append((nx, ny))
    return None, []


def connected_area(area: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """(X, Y) bool: the free cells of `area` joined by shortest paths over free cells.

    A DC drawn on a map with walls may fall apart into pieces that connect only outside it (a
    quadrant across rooms and corridors). Held to the DC itself, an agent would work the first
    piece it reaches all episode. From a piece, this adds, one at a time, the nearest other
    piece and a shortest path to it (the path's cells are passage only: they hold no object of
    the agent's own); pieces in a part of the map that no path reaches are joined among
    themselves the same way.
    """
    free = np.asarray(area, dtype=bool) & ~walls
    labels, count = region_labels(free)
    if count <= 1:
        return free
    out = np.zeros_like(free)
    for piece in range(1, count + 1):
        if out[labels == piece].any():
            continue                       # already joined from an earlier piece
        joined = labels == piece
        while True:
            reached, path = _nearest_piece(joined, labels, walls)
            if reached is None:
                break
            joined |= labels == labels[reached]
            for cell in path:
                joined[cell] = True
        out |= joined
    return out


MAPS_CACHED = 8
"""Maps whose distance fields are kept (FIELDS)."""
FIELDS: OrderedDict = OrderedDict()
"""(map shape, packed walls) -> the distance fields of its DCs, shared by every DCGuard on that
map in the process: 128 composed policies on one map with 5 DC shapes search 5 fields, not
640 (docs/FLEET.md)."""


class DCGuard:
    """Moves an instructed agent may not take (module docstring).

    walls: (X, Y) bool of the map. Distance fields (None for an entire DC) are cached per DC
    (the last CACHE_SIZE), shared by the guards on the same map (FIELDS).
    """

    def __init__(self, walls: np.ndarray):
        self.walls = np.asarray(walls, dtype=bool)
        key = (self.walls.shape, np.packbits(self.walls).tobytes())
        if key not in FIELDS:
            FIELDS[key] = OrderedDict()
            while len(FIELDS) > MAPS_CACHED:
                FIELDS.popitem(last=False)
        self.cache = FIELDS[key]
        self.guarded = 0            # agent-steps on which the guard forbade a move

    def distances(self, dc: np.ndarray) -> np.ndarray | None:
        """The distance field of `dc`, or None when it constrains nothing (entire)."""
        key = np.packbits(dc).tobytes()
        if key in self.cache:
            self.cache.move_to_end(key)
            return self.cache[key]
        field = None if (dc | self.walls).all() else \
            distance_to_dc(self.walls, connected_area(dc, self.walls))
        self.cache[key] = field
        if len(self.cache) > CACHE_SIZE:
            self.cache.popitem(last=False)
        return field

    def avoid(self, positions: np.ndarray, dcs: np.ndarray) -> np.ndarray:
        """(..., A) bool: the moves to avoid for agents at positions (..., 2) with DCs
        (..., X, Y)."""
        lead = positions.shape[:-1]
        flat_pos = positions.reshape(-1, 2)
        flat_dcs = dcs.reshape((-1,) + dcs.shape[-2:])
        out = np.zeros((len(flat_pos), len(ACTION_DELTAS)), dtype=bool)
        width, height = self.walls.shape
        for k, ((x, y), dc) in enumerate(zip(flat_pos, flat_dcs)):
            field = self.distances(dc)
            if field is None or field[x, y] == UNREACHABLE:
                continue
            here = field[x, y]
            for a, (dx, dy) in enumerate(ACTION_DELTAS):
                nx, ny = x + dx, y + dy
                if not (0 <= nx < width and 0 <= ny < height) or self.walls[nx, ny]:
                    out[k, a] = True                       # a push into a wall: never useful
                elif here == 0:
                    out[k, a] = field[nx, ny] > 0          # would leave the DC
                else:
                    out[k, a] = field[nx, ny] >= here      # no closer to the DC
            self.guarded += int(out[k].any())
        return out.reshape(lead + (len(ACTION_DELTAS),))
