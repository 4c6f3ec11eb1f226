"""Observations: the exact arrays the networks take (paper §III-C).

- local view: (B, N, C, R, R) centred on each agent, axes [channel, x, y]. With
  agent_channels = 'per_agent' (the paper's N_c = N + 2) the channels are: the observing agent
  itself, then every other agent in index order, walls, objects. With 'self_others' (N-independent,
  C = 4): self, all other agents, walls, objects. Cells outside the map count as wall.
- positional matrix: (..., X, Y), 1 at the agent's cell (built where it is needed; replay and
  messages carry the position instead).
- DC and ADC planes: (B, N, X, Y).
- seen memory (networks with model.memory 'seen' or 'team'; beyond the paper): (B, N, X, Y),
  for each cell decay ** (steps since it was last in the agent's local view), 0 if never; kept
  by `SeenMemory` from the agent's own positions alone ('seen'), or also from its teammates'
  views where its ADC is above 0 ('team': the state carries every agent's position); with
  'both', (B, N, 2, X, Y): the own memory, then the team's (`MemoryPair`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sfda_ros.core.config import MEMORIES


@dataclass(frozen=True, eq=False)
class Observation:
    """What every agent observes at one step (arrays are read-only views where possible)."""

    local_view: np.ndarray
    """(B, N, C, R, R) float32, axes [channel, x, y]."""
    positions: np.ndarray
    """(B, N, 2) int64 [x, y]."""
    dc: np.ndarray
    """(B, N, X, Y) float32, the agent's own DC."""
    adc: np.ndarray
    """(B, N, X, Y) float32, the sum of the other agents' DCs."""


def n_local_channels(n_agents: int, agent_channels: str = 'per_agent') -> int:
    """C of the local view: N + 2 ('per_agent') or 4 ('self_others')."""
    if agent_channels == 'per_agent':
        return n_agents + 2
    if agent_channels == 'self_others':
        return 4
    raise ValueError(f"agent_channels = {agent_channels!r}: expected 'per_agent' or "
                     f"'self_others'")


def agent_channel_index(n_agents: int, agent_channels: str = 'per_agent') -> np.ndarray:
    """(N, N) int: the channel in which observer i sees agent j."""
    i, j = np.meshgrid(np.arange(n_agents), np.arange(n_agents), indexing='ij')
    if agent_channels == 'self_others':
        return np.where(i == j, 0, 1)
    n_local_channels(n_agents, agent_channels)  # validates the name
    return np.where(i == j, 0, np.where(j < i, j + 1, j))


def local_views(walls: np.ndarray, objects: np.ndarray, positions: np.ndarray,
                view_size: int = 7, agent_channels: str = 'per_agent',
                dtype=np.float32, observers=None) -> np.ndarray:
    """Build the agents' local views.

    Args:
        walls: (X, Y) bool.
        objects: (B, X, Y) bool.
        positions: (B, N, 2) int [x, y], inside the map.
        view_size: R, odd.
        agent_channels: 'per_agent' or 'self_others'.
        observers: (M,) int, the agents whose views to build (default: all N, M = N). One
            agent's view costs O(N) this way instead of the O(N^2) of every view.
    Returns:
        (B, M, C, R, R) of `dtype`, C = n_local_channels(N, agent_channels).
    """
    objects = np.asarray(objects, dtype=bool)
    positions = np.asarray(positions, dtype=np.int64)
    n_envs, n_agents, _ = positions.shape
    observers = (np.arange(n_agents) if observers is None
                 else np.asarray(observers, dtype=np.int64).reshape(-1))
    mine = positions[:, observers]                   # (B, M, 2)
    radius = view_size // 2
    n_channels = n_local_channels(n_agents, agent_channels)
    walls_padded = np.pad(np.asarray(walls, dtype=bool), radius, constant_values=True)
    objects_padded = np.pad(objects, ((0, 0), (radius, radius), (radius, radius)))
    offsets = np.arange(view_size)
    xs = mine[..., 0, None] + offsets                # (B, M, R) in padded coordinates
    ys = mine[..., 1, None] + offsets
    view = np.zeros((n_envs, len(observers), n_channels, view_size, view_size), dtype=dtype)
    view[:, :, -2] = walls_padded[xs[..., :, None], ys[..., None, :]]
    env_index = np.arange(n_envs)[:, None, None, None]
    view[:, :, -1] = objects_padded[env_index, xs[..., :, None], ys[..., None, :]]
    # Agent channels: observer i sees agent j at offset pos_j - pos_i when inside the window.
    relative = positions[:, None, :, :] - mine[:, :, None, :] + radius       # (B, M, j, 2)
    visible = ((relative >= 0) & (relative < view_size)).all(-1)             # (B, M, j)
    channel = np.broadcast_to(agent_channel_index(n_agents, agent_channels)[observers],
                              visible.shape)
    b, i, j = np.nonzero(visible)
    view[b, i, channel[b, i, j], relative[b, i, j, 0], relative[b, i, j, 1]] = 1
    return view


def positional_matrix(positions: np.ndarray, shape: tuple[int, int],
                      dtype=np.float32) -> np.ndarray:
    """One-hot position planes.

    Args:
        positions: (..., 2) int [x, y].
        shape: (X, Y).
    Returns:
        (..., X, Y) of `dtype`, 1 at the agent's cell.
    """
    positions = np.asarray(positions, dtype=np.int64)
    lead = positions.shape[:-1]
    planes = np.zeros((int(np.prod(lead, dtype=np.int64)), shape[0] * shape[1]), dtype=dtype)
    flat = positions.reshape(-1, 2)
    planes[np.arange(len(flat)), flat[:, 0] * shape[1] + flat[:, 1]] = 1
    return planes.reshape(*lead, *shape)


NEVER_SEEN = 255
"""SeenMemory age of a cell never in view (or too long ago to matter: decay ** 255 ~ 0)."""


def seen_planes(ages: np.ndarray, decay: float) -> np.ndarray:
    """(..., X, Y) uint8 ages -> (..., X, Y) float32 decay ** age, 0 where NEVER_SEEN."""
    ages = np.asarray(ages)
    powers = np.float32(decay) ** np.arange(NEVER_SEEN + 1, dtype=np.float32)
    powers[NEVER_SEEN] = 0.0
    return powers[ages]


class SeenMemory:
    """For B x N agents, how many steps ago each cell was last inside the agent's view.

    `update(positions)` once per decision: every age grows by one (saturating at NEVER_SEEN)
    and the cells of the view around the agent's position become 0. An agent whose position is
    neither its last one nor a neighbour of it (a new episode, a restarted sim) starts afresh.
    The team's memory (`team=True`, model.memory 'team') also takes the team's positions and
    the agents' ADCs: the cells of a teammate's view where the agent's ADC is above 0 become 0
    as well.
    """

    def __init__(self, n_envs: int, n_agents: int, shape: tuple[int, int], view_size: int = 7,
                 team: bool = False):
        self.shape = (int(n_envs), int(n_agents)) + tuple(int(s) for s in shape)
        self.radius = view_size // 2
        self.team = bool(team)
        self.reset()

    def reset(self) -> None:
        self.ages = np.full(self.shape, NEVER_SEEN, dtype=np.uint8)
        self.last_positions = None

    def update(self, positions: np.ndarray, team: np.ndarray | None = None,
               adcs: np.ndarray | None = None) -> np.ndarray:
        """The ages after this step, (B, N, X, Y) uint8 (a view).

        Args:
            positions: (B, N, 2) int, the agents whose memory this is.
            team: (B, M, 2) int, every agent's position in the same environments (the agents
                themselves among them or not: their own view is 0 anyway). Read by the team's
                memory only, as `adcs`.
            adcs: (B, N, X, Y), the agents' ADCs (any scale: only > 0 is read).
        """
        if self.team and (team is None or adcs is None):
            raise ValueError("the team's memory needs the team's positions and the ADCs")
        positions = np.asarray(positions, dtype=np.int64)
        if self.last_positions is not None:
            jumped = np.abs(positions - self.last_positions).sum(-1) > 1
            self.ages[jumped] = NEVER_SEEN
        self.last_positions = positions.copy()
        self.ages[self.ages < NEVER_SEEN] += 1
        x_size, y_size = self.shape[2:]
        r = self.radius
        if self.team:
            team = np.asarray(team, dtype=np.int64)
            in_view = np.zeros((self.shape[0],) + self.shape[2:], dtype=bool)     # (B, X, Y)
            for b, m in np.ndindex(*team.shape[:2]):
                x, y = team[b, m]
                in_view[b, max(0, x - r):x + r + 1, max(0, y - r):y + r + 1] = True
            self.ages[in_view[:, None] & (np.asarray(adcs) > 0)] = 0
        for b, n in np.ndindex(*self.shape[:2]):
            x, y = positions[b, n]
            self.ages[b, n, max(0, x - r):x + r + 1, max(0, y - r):y + r + 1] = 0
        return self.ages

    def planes(self, decay: float) -> np.ndarray:
        """(B, N, X, Y) float32 network input (seen_planes)."""
        return seen_planes(self.ages, decay)


class MemoryPair:
    """model.memory 'both': an agent's own seen memory and the team's, side by side.

    The same interface as SeenMemory; `update` and `planes` return (B, N, 2, X, Y): [..., 0,
    :, :] the own memory (SeenMemory), [..., 1, :, :] the team's (SeenMemory with team=True).
    """

    def __init__(self, n_envs: int, n_agents: int, shape: tuple[int, int],
                 view_size: int = 7):
        self.own = SeenMemory(n_envs, n_agents, shape, view_size)
        self.team = SeenMemory(n_envs, n_agents, shape, view_size, team=True)
        self.shape = self.own.shape
        """(B, N, X, Y): the shape of one of the two memories."""
        self.ages = np.stack([self.own.ages, self.team.ages], axis=2)

    def reset(self) -> None:
        self.own.reset()
        self.team.reset()
        self.ages = np.stack([self.own.ages, self.team.ages], axis=2)

    def update(self, positions: np.ndarray, team: np.ndarray | None = None,
               adcs: np.ndarray | None = None) -> np.ndarray:
        """The ages after this step, (B, N, 2, X, Y) uint8; arguments as SeenMemory.update."""
        own = self.own.update(positions)
        self.ages = np.stack([own, self.team.update(positions, team, adcs)], axis=2)
        return self.ages

    def planes(self, decay: float) -> np.ndarray:
        """(B, N, 2, X, Y) float32 network input (seen_planes)."""
        return seen_planes(self.ages, decay)


def make_memory(kind: str, n_envs: int, n_agents: int, shape: tuple[int, int],
                view_size: int = 7) -> SeenMemory | MemoryPair | None:
    """The memory a model.memory of `kind` keeps ('seen', 'team' or 'both'); None for ''."""
    if not kind:
        return None
    if kind == 'both':
        return MemoryPair(n_envs, n_agents, shape, view_size)
    if kind not in MEMORIES:
        raise ValueError(f'model.memory {kind!r}: expected one of {list(MEMORIES)}')
    return SeenMemory(n_envs, n_agents, shape, view_size, team=kind == 'team')


def memory_planes_shape(kind: str, shape: tuple[int, int]) -> tuple[int, ...]:
    """The (..., X, Y) trailing shape of one agent's memory ages: (X, Y), or (2, X, Y) for
    'both'."""
    return ((2,) if kind == 'both' else ()) + tuple(int(s) for s in shape)
