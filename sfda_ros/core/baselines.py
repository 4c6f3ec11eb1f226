"""Scripted policies: reference figures for everything learned.

- random: a uniformly random move.
- greedy: one step along a shortest path (walls and the other agents are obstacles) to the
  nearest object inside the agent's own DC; a random move when none is reachable.
- adc_greedy: greedy, except that an agent whose DC is the entire map only targets the objects
  lying where its ADC is lowest, i.e. where the fewest other agents were sent (the behaviour
  sfDA7-X should learn). Instructed agents act as in greedy.
Ties between equally short first steps are broken at random, so agents do not lock into loops.

Every policy sees the full state (walls, objects, positions, DCs, ADCs), batched over B x N.
"""

from __future__ import annotations

import numpy as np

from sfda_ros.core.game import ACTION_DELTAS

SCRIPTED_POLICIES = ('random', 'greedy', 'adc_greedy')
_UNREACHED = np.iinfo(np.int32).max


def distance_to_targets(passable: np.ndarray, targets: np.ndarray,
                        stop_at: np.ndarray | None = None) -> np.ndarray:
    """Multi-source BFS distance from `targets` over `passable` cells (4-neighbourhood).

    Args:
        passable: (M, X, Y) bool, cells a path may use.
        targets: (M, X, Y) bool, distance 0 cells (only passable ones count).
        stop_at: (M, 2) int [x, y]; the search stops once every one of these cells is reached.
    Returns:
        (M, X, Y) int32 distances, _UNREACHED where no path was found (or not searched yet).
    """
    dist = np.full(passable.shape, _UNREACHED, dtype=np.int32)
    frontier = targets & passable
    dist[frontier] = 0
    visited = frontier.copy()
    rows = np.arange(len(passable))
    step = 0
    while frontier.any():
        if stop_at is not None and visited[rows, stop_at[:, 0], stop_at[:, 1]].all():
            break
        step += 1
        grown = np.zeros_like(frontier)
        grown[:, 1:] |= frontier[:, :-1]
        grown[:, :-1] |= frontier[:, 1:]
        grown[:, :, 1:] |= frontier[:, :, :-1]
        grown[:, :, :-1] |= frontier[:, :, 1:]
        frontier = grown & passable & ~visited
        visited |= frontier
        dist[frontier] = step
    return dist


class ScriptedPolicy:
    """A scripted policy; `act` maps the full state to (B, N) actions."""

    def __init__(self, name: str, seed: int = 0):
        if name not in SCRIPTED_POLICIES:
            raise ValueError(f'unknown scripted policy {name!r}; expected one of '
                             f'{list(SCRIPTED_POLICIES)}')
        self.name = name
        self.rng = np.random.default_rng(seed)

    def act(self, walls: np.ndarray, objects: np.ndarray, positions: np.ndarray,
            dcs: np.ndarray, adcs: np.ndarray | None = None) -> np.ndarray:
        """Actions for every agent.

        Args:
            walls: (X, Y) bool.
            objects: (B, X, Y) bool.
            positions: (B, N, 2) int [x, y].
            dcs: (B, N, X, Y) bool / 0-1.
            adcs: (B, N, X, Y) counts; needed by adc_greedy only.
        Returns:
            (B, N) int64 actions.
        """
        positions = np.asarray(positions, dtype=np.int64)
        n_envs, n_agents, _ = positions.shape
        if self.name == 'random':
            return self.rng.integers(len(ACTION_DELTAS), size=(n_envs, n_agents))
        dcs = np.asarray(dcs, dtype=bool)
        targets = np.asarray(objects, dtype=bool)[:, None] & dcs            # (B, N, X, Y)
        if self.name == 'adc_greedy':
            if adcs is None:
                raise ValueError('adc_greedy needs the ADCs')
            targets = _lowest_adc_targets(targets, dcs, np.asarray(adcs), ~walls)
        shape = walls.shape
        # Agent i's obstacles: walls and every other agent.
        occupancy = np.zeros((n_envs,) + shape, dtype=bool)
        env_index = np.arange(n_envs)[:, None]
        occupancy[env_index, positions[..., 0], positions[..., 1]] = True
        passable = np.repeat(~walls[None, None] & ~occupancy[:, None], n_agents, axis=1)
        agent_index = np.arange(n_agents)[None, :]
        passable[env_index, agent_index, positions[..., 0], positions[..., 1]] = True
        flat_positions = positions.reshape(-1, 2)
        dist = distance_to_targets(passable.reshape((-1,) + shape),
                                   targets.reshape((-1,) + shape), stop_at=flat_positions)
        neighbours = flat_positions[:, None, :] + ACTION_DELTAS[None]          # (M, 4, 2)
        inside = ((neighbours >= 0) & (neighbours < shape)).all(-1)
        clipped = np.clip(neighbours, 0, np.array(shape) - 1)
        rows = np.arange(len(flat_positions))[:, None]
        cost = dist[rows, clipped[..., 0], clipped[..., 1]].astype(np.float64)
        cost[~inside] = _UNREACHED
        cost += self.rng.random(cost.shape) * 0.5                            # random ties
        # The fallback is drawn for every agent every step, so one agent's draws never depend
        # on how many others are stuck (per-agent policy nodes then agree with the core).
        fallback = self.rng.integers(len(ACTION_DELTAS), size=len(cost))
        stuck = cost.min(axis=1) >= _UNREACHED
        best = np.where(stuck, fallback, cost.argmin(axis=1))
        return best.reshape(n_envs, n_agents)


def _lowest_adc_targets(targets: np.ndarray, dcs: np.ndarray, adcs: np.ndarray,
                        free: np.ndarray) -> np.ndarray:
    """Restrict entire-DC agents' targets (B, N, X, Y) to the objects where their ADC is lowest."""
    entire = (dcs | ~free).all(axis=(-2, -1))                               # (B, N)
    masked = np.where(targets, adcs, np.inf)
    lowest = masked.min(axis=(-2, -1), keepdims=True)
    preferred = targets & (adcs == lowest)
    return np.where(entire[..., None, None], preferred, targets)


def make_scripted_policy(name: str, seed: int = 0) -> ScriptedPolicy:
    """A scripted policy by name: random, greedy or adc_greedy."""
    return ScriptedPolicy(name, seed)
