"""Training DC distributions: which DC every agent of every environment gets per episode.

- ``uniform`` (the paper, Fig. 8): each agent draws one DC of ``train.dc_set`` uniformly and
  independently ({entire, half0..3}). "Three agents on one half, the fourth free" (the biased
  cases of the paper's execution tables) is then rare: 4 * 4 * (1/5)^4 = 2.6 % of episodes.
- ``rich`` (beyond the paper, for users who publish their own areas): a mixture of
    * ``paper``  (weight 0.25): the uniform draw above;
    * ``team``   (0.25): one region R for k = 1..N-1 agents, ``entire`` for the others, so the
      free agents learn to leave R to the instructed ones (the biased cases are k = N-1 with
      R a half);
    * ``cover``  (0.20): k = 1..N-1 agents get distinct parts of a partition (halves or
      quadrants), the others ``entire``: the free agents learn to go to the open parts;
    * ``mixed``  (0.30): every agent its own random shape;
  and, before that mixture, with probability ``open_share`` (``train.dc_open_share``, default
  0) every agent gets ``entire``: the team nobody instructed, which the mixture draws in 0.27 %
  of 3-agent, 0.04 % of 4-agent and 0.005 % of 6-agent episodes (every ADC is then the whole
  map, an input seen nowhere else).
  A random shape is ``entire`` (0.15), a half (0.20), a quadrant (0.20), an axis-aligned
  rectangle (0.20), a polygon (0.10: 5-8 vertices around a centre, star-shaped, so often not
  convex; what `dc --polygon` and a fleet's areas in metres give) or the union of two
  rectangles (0.15); a rectangle or polygon holds at least ``MIN_OBJECT_CELLS`` cells where
  objects can appear, so a DC never leaves its agent without reward to find.
"""

from __future__ import annotations

import numpy as np

from sfda_ros.core.dc import DCError, named_dc, polygon_dc, QUADRANT_DCS, TRAINING_DCS

DC_SAMPLERS = ('uniform', 'rich')
MIX_WEIGHTS = {'paper': 0.25, 'team': 0.25, 'cover': 0.20, 'mixed': 0.30}
SHAPE_WEIGHTS = {'entire': 0.15, 'half': 0.20, 'quadrant': 0.20, 'rect': 0.20, 'polygon': 0.10,
                 'union': 0.15}
MIN_OBJECT_CELLS = 30
HALVES = TRAINING_DCS[1:]


class DCSampler:
    """Draws (B, N, X, Y) bool DCs for B episodes of N agents.

    Args:
        kind: 'uniform' or 'rich' (module docstring).
        dc_set: the DC names of the uniform draw (and of the ``paper`` part of ``rich``).
        object_area: (X, Y) bool, where objects can appear (rectangles must hold some).
        n_agents: N.
        open_share: with ``rich``, the share of episodes in which every agent gets ``entire``.
    """

    def __init__(self, kind: str, dc_set, object_area: np.ndarray, n_agents: int,
                 open_share: float = 0.0):
        if kind not in DC_SAMPLERS:
            raise DCError(f'unknown DC sampler {kind!r}; expected one of {list(DC_SAMPLERS)}')
        if not 0.0 <= open_share <= 1.0:
            raise DCError(f'open_share = {open_share}: expected a share in [0, 1]')
        self.open_share = float(open_share)
        self.kind = kind
        self.object_area = np.asarray(object_area, dtype=bool)
        self.shape = self.object_area.shape
        self.n_agents = int(n_agents)
        self.library = np.stack([named_dc(name, self.shape) for name in dc_set])
        self.entire = named_dc('entire', self.shape)
        self.halves = np.stack([named_dc(name, self.shape) for name in HALVES])
        self.quadrants = np.stack([named_dc(name, self.shape) for name in QUADRANT_DCS])
        self._modes = list(MIX_WEIGHTS)
        self._mode_p = np.array(list(MIX_WEIGHTS.values()))
        self._shapes = list(SHAPE_WEIGHTS)
        self._shape_p = np.array(list(SHAPE_WEIGHTS.values()))

    def draw(self, rng: np.random.Generator, n_envs: int) -> np.ndarray:
        """(B, N, X, Y) bool: one DC per agent per environment."""
        n = self.n_agents
        if self.kind == 'uniform':
            return self.library[rng.integers(0, len(self.library), size=(n_envs, n))]
        out = np.empty((n_envs, n) + self.shape, dtype=bool)
        for env in range(n_envs):
            # Drawn only when asked for, so that runs with open_share 0 draw as before.
            if self.open_share > 0.0 and rng.random() < self.open_share:
                out[env] = self.entire
                continue
            mode = self._modes[rng.choice(len(self._modes), p=self._mode_p)]
            out[env] = self._draw_team(rng, mode)
        return out

    def _draw_team(self, rng: np.random.Generator, mode: str) -> np.ndarray:
        n = self.n_agents
        if mode == 'paper' or n == 1:
            return self.library[rng.integers(0, len(self.library), size=n)]
        if mode == 'mixed':
            return np.stack([self.random_shape(rng) for _ in range(n)])
        dcs = np.broadcast_to(self.entire, (n,) + self.shape).copy()
        k = int(rng.integers(1, n))                         # instructed agents, 1..N-1
        chosen = rng.permutation(n)[:k]
        if mode == 'team':
            region = self.random_shape(rng, allow_entire=False)
            dcs[chosen] = region
        else:                     # cover: distinct parts, at least one part left open
            parts = (self.halves[:2], self.halves[2:], self.quadrants)[rng.integers(0, 3)]
            order = rng.permutation(len(parts))
            for slot, agent in enumerate(chosen[:len(parts) - 1]):
                dcs[agent] = parts[order[slot]]
        return dcs

    def random_shape(self, rng: np.random.Generator, allow_entire: bool = True) -> np.ndarray:
        """One (X, Y) bool DC drawn from SHAPE_WEIGHTS."""
        p = self._shape_p.copy()
        if not allow_entire:
            p[self._shapes.index('entire')] = 0.0
        kind = self._shapes[rng.choice(len(self._shapes), p=p / p.sum())]
        if kind == 'entire':
            return self.entire.copy()
        if kind == 'half':
            return self.halves[rng.integers(0, len(self.halves))].copy()
        if kind == 'quadrant':
            return self.quadrants[rng.integers(0, len(self.quadrants))].copy()
        if kind == 'polygon':
            return self.random_polygon(rng)
        dc = self.random_rect(rng)
        if kind == 'union':
            dc |= self.random_rect(rng)
        return dc

    def random_polygon(self, rng: np.random.Generator) -> np.ndarray:
        """A star-shaped polygon of 5-8 vertices (sorted angles, radii 0.35-1 of a size up to
        half the map's shorter side) around a centre inside the map, on the grid by the rule
        of core.dc.polygon_dc; it holds at least MIN_OBJECT_CELLS object cells (else the
        quadrant around its centre)."""
        x_size, y_size = self.shape
        need = min(MIN_OBJECT_CELLS, self.object_area.sum())
        for _ in range(20):
            n = int(rng.integers(5, 9))
            angles = np.sort(rng.uniform(0.0, 2 * np.pi, size=n))
            size = rng.uniform(0.25, 0.5) * min(x_size, y_size) + 2.0
            radii = size * rng.uniform(0.35, 1.0, size=n)
            centre = rng.uniform((0.0, 0.0), (x_size, y_size))
            vertices = centre + np.stack([radii * np.cos(angles), radii * np.sin(angles)], -1)
            try:
                dc = polygon_dc(vertices, self.shape, 1.0, (0.0, 0.0))
            except DCError:
                continue              # the polygon missed every cell
            if (dc & self.object_area).sum() >= need:
                return dc
        return self.quadrants[rng.integers(0, len(self.quadrants))].copy()

    def random_rect(self, rng: np.random.Generator) -> np.ndarray:
        """An axis-aligned rectangle, 6 .. 3/4 X wide and 4 .. 3/4 Y high, holding at least
        MIN_OBJECT_CELLS object cells (else the quadrant around its centre)."""
        x_size, y_size = self.shape
        for _ in range(20):
            w = int(rng.integers(6, max(7, 3 * x_size // 4 + 1)))
            h = int(rng.integers(4, max(5, 3 * y_size // 4 + 1)))
            x0 = int(rng.integers(0, max(1, x_size - w + 1)))
            y0 = int(rng.integers(0, max(1, y_size - h + 1)))
            dc = np.zeros(self.shape, dtype=bool)
            dc[x0:x0 + w, y0:y0 + h] = True
            if (dc & self.object_area).sum() >= min(MIN_OBJECT_CELLS, self.object_area.sum()):
                return dc
        return self.quadrants[rng.integers(0, len(self.quadrants))].copy()
