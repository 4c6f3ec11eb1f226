"""What a viewer draws of a game state, rclpy-free: the outline of an area, the collections of
the last steps. The `viz` node's markers (ros/markers.py) are built from these.

Coordinates are in cells: cell (x, y) spans [x, x + 1] x [y, y + 1], so corner (x, y) is the
cell's lower-left corner and its centre is (x + 0.5, y + 0.5).
"""

from __future__ import annotations

import collections

import numpy as np

AGENT_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                 (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))
"""One colour per agent (matplotlib's tab10, RGB 0-255, repeating after 10): the RViz markers
and the animations draw agent i alike."""


def outline_segments(area: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The boundary of a cell area as unit edges.

    Args:
        area: (X, Y) bool.
    Returns:
        segments: (M, 2, 2) float, the two corner points [x, y] of each boundary edge (an edge
            between a cell of the area and one outside it or the map's border).
        inward: (M, 2) float, the unit normal of each edge pointing into the area (to draw
            several outlines of one edge side by side, each moved inward by its own inset).
    """
    area = np.asarray(area, dtype=bool)
    padded = np.pad(area, 1)
    inner = padded[1:-1, 1:-1]
    segments, inward = [], []
    # (neighbour offset, the edge's two corners relative to the cell, inward normal)
    sides = (((-1, 0), ((0, 0), (0, 1)), (1, 0)),      # left edge
             ((1, 0), ((1, 0), (1, 1)), (-1, 0)),      # right edge
             ((0, -1), ((0, 0), (1, 0)), (0, 1)),      # bottom edge
             ((0, 1), ((0, 1), (1, 1)), (0, -1)))      # top edge
    for (dx, dy), corners, normal in sides:
        neighbour = padded[1 + dx:padded.shape[0] - 1 + dx, 1 + dy:padded.shape[1] - 1 + dy]
        xs, ys = np.nonzero(inner & ~neighbour)
        base = np.stack([xs, ys], axis=-1).astype(np.float64)[:, None, :]    # (m, 1, 2)
        segments.append(base + np.asarray(corners, dtype=np.float64)[None])
        inward.append(np.tile(np.asarray(normal, dtype=np.float64), (len(xs), 1)))
    return (np.concatenate(segments).reshape(-1, 2, 2),
            np.concatenate(inward).reshape(-1, 2))


def collected_cells(objects_before: np.ndarray, objects_after: np.ndarray,
                    positions_after: np.ndarray) -> np.ndarray:
    """(K, 2) int cells where an object was collected in one step: it lay there before and an
    agent stands there after (a collected object respawns elsewhere at once).

    objects_before / objects_after: (X, Y) bool; positions_after: (N, 2) int cells.
    """
    positions = np.asarray(positions_after, dtype=np.int64).reshape(-1, 2)
    if positions.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    before = np.asarray(objects_before, dtype=bool)
    was_there = before[positions[:, 0], positions[:, 1]]
    return np.unique(positions[was_there], axis=0)


class CollectionTrail:
    """The collections of the last `steps` states, newest last: add each state's cells."""

    def __init__(self, steps: int = 10):
        if steps < 1:
            raise ValueError(f'trail steps {steps}: expected >= 1')
        self.recent = collections.deque(maxlen=int(steps))

    def add(self, cells: np.ndarray) -> None:
        self.recent.append(np.asarray(cells, dtype=np.int64).reshape(-1, 2))

    def clear(self) -> None:
        self.recent.clear()

    def cells(self) -> tuple[np.ndarray, np.ndarray]:
        """((K, 2) int cells, (K,) int age in steps: 0 for the newest state's)."""
        if not self.recent:
            return np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64)
        ages = [np.full(len(c), len(self.recent) - 1 - k) for k, c in enumerate(self.recent)]
        return np.concatenate(list(self.recent)), np.concatenate(ages).astype(np.int64)
