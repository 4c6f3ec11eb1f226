"""Scripted policies: reference figures for everything learned.

Full state (they see every object; the teacher of core/imitation.py):
- random: a uniformly random move.
- greedy: one step along a shortest path (walls and the other agents are obstacles) to the
  nearest object inside the agent's own DC; a random move that stays in the DC when none is
  reachable.
- adc_greedy: greedy, except that an agent whose DC is the entire map only targets the objects
  lying where its ADC is lowest, i.e. where the fewest other agents were sent (the behaviour
  sfDA7-X should learn). Instructed agents act as in greedy.
Ties between equally short first steps are broken at random, so agents do not lock into loops.

The networks' information (`LocalScriptedPolicy`; the fair reference for a learned policy):
- local_greedy: what sfDA6-X sees: the 7 x 7 view (objects and agents in it), the map, its
  own position and its DC. It walks to the nearest object it sees inside its DC; seeing none,
  it walks to a waypoint: the cell of its DC it saw least recently (never seen first), the
  nearest such cell, kept until it is reached or comes into view.
- local_adc_greedy: what sfDA7-X sees, the ADC as well: an uninstructed agent (DC entire) works
  the cells where its ADC is lowest (no other DC covers them, when there are such cells), as
  adc_greedy does; instructed agents act as in local_greedy.
They keep one waypoint and the time each cell was last in view: a memory the networks lack.
- local_scout / local_adc_scout: the same information and areas, a better explorer. Seeing no
  object of its area, the agent heads for the cell whose view promises the most new objects
  per step of travel: a cell's value is the chance an object appeared there since it was last
  in view, 1 - exp(-age / refill_steps) (objects respawn uniformly, so a cell refills at a
  steady rate; 1 if never seen), a candidate's gain is the sum of those values over the view
  it would have there (its area, outside the current view), and its score is
  gain / (path length + 1). It re-plans every step, so its choice depends only on when it saw
  each cell: the ages the networks' seen memory holds too (as decay ** age).
- local_adc_team_scout: local_adc_scout in a team. Its memory also counts as seen the cells
  in a teammate's view where its ADC is above 0 (another agent's DC covers them, so that
  agent may have taken what was there; where the ADC is 0 only this agent works); and it
  leaves an object of its area to a teammate in its own view who is strictly nearer to it
  (Chebyshev) and whose work area holds it (an instructed teammate's DC, an uninstructed
  one's open area: a teammate that would not take it is no reason to leave it). The
  networks with `model.memory: team` hold the same memory (core.observation.SeenMemory with
  the team's positions). It reads every agent's position, which the state carries (the sim's
  and the fleet bridge's).

Every policy is batched over B x N; `act(walls, objects, positions, dcs, adcs)` takes the
full arrays and the local scripts read from them only what their view holds.
"""

from __future__ import annotations

import numpy as np

from sfda_ros.core.game import ACTION_DELTAS
from sfda_ros.core.guards import move_targets

FULL_STATE_POLICIES = ('random', 'greedy', 'adc_greedy')
ADC_POLICIES = ('adc_greedy', 'local_adc_greedy', 'local_adc_scout', 'local_adc_team_scout')
"""The scripts that read the ADC."""
LOCAL_POLICIES = ('local_greedy', 'local_adc_greedy', 'local_scout', 'local_adc_scout',
                  'local_adc_team_scout')
SCRIPTED_POLICIES = FULL_STATE_POLICIES + LOCAL_POLICIES
_UNREACHED = np.iinfo(np.int32).max
SCOUT_REFILL_STEPS = 100.0
"""local_*_scout's time scale of a cell's refill (chosen on seeds 201-202, paper_biased)."""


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
        if name not in FULL_STATE_POLICIES:
            raise ValueError(f'unknown scripted policy {name!r}; expected one of '
                             f'{list(FULL_STATE_POLICIES)}')
        self.name = name
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Nothing to forget (the full-state policies keep no memory)."""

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
        cost = self.first_step_costs(walls, objects, positions, dcs, adcs)
        cost = cost.reshape(n_envs * n_agents, len(ACTION_DELTAS))
        cost += self.rng.random(cost.shape) * 0.5                            # random ties
        # The fallback is drawn for every agent every step, so one agent's draws never depend
        # on how many others are stuck (per-agent policy nodes then agree with the core).
        fallback = self.rng.integers(len(ACTION_DELTAS), size=len(cost))
        stuck = cost.min(axis=1) >= _UNREACHED
        if stuck.any():     # only the agents that take it: the DCs' copy is per agent
            walls = np.asarray(walls, dtype=bool)
            stuck_dcs = np.asarray(dcs).reshape((-1,) + walls.shape)[stuck].astype(bool)
            fallback[stuck] = _keep_in_area(fallback[stuck], walls,
                                            positions.reshape(-1, 2)[stuck], stuck_dcs)
        best = np.where(stuck, fallback, cost.argmin(axis=1))
        return best.reshape(n_envs, n_agents)

    def first_step_costs(self, walls: np.ndarray, objects: np.ndarray, positions: np.ndarray,
                         dcs: np.ndarray, adcs: np.ndarray | None = None) -> np.ndarray:
        """Path length to the policy's nearest target after each first step (greedy and
        adc_greedy; the teacher's labels in core/imitation.py).

        Args: as `act`.
        Returns:
            (B, N, A) float64: the BFS distance from the cell each action leads to (0 when it
            holds a target), _UNREACHED where the action leaves the map, hits a wall or no
            target can be reached from there.
        """
        if self.name == 'random':
            raise ValueError('the random policy has no step costs')
        positions = np.asarray(positions, dtype=np.int64)
        n_envs, n_agents, _ = positions.shape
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
        return cost.reshape(n_envs, n_agents, len(ACTION_DELTAS))


def _keep_in_area(drawn: np.ndarray, walls: np.ndarray, positions: np.ndarray,
                  dcs: np.ndarray) -> np.ndarray:
    """The fallback move of an agent with no target: the drawn one, or, where that leaves the
    map, hits a wall or leaves the agent's DC, the next move in ACTION_DELTAS order (cyclic)
    that does none of these; the drawn one where every move does. So an instructed agent whose
    DC holds no object waits inside it instead of wandering into the other DCs (a fleet's
    tasks do not respawn), and no extra random number is drawn.

    Args:
        drawn: (M,) int64 moves; walls: (X, Y) bool; positions: (M, 2) int64; dcs: (M, X, Y)
            bool.
    Returns:
        (M,) int64.
    """
    x, y, inside = move_targets(positions, walls.shape)                        # (M, A)
    rows = np.arange(len(drawn))[:, None]
    allowed = inside & ~walls[x, y] & dcs[rows, x, y]                           # (M, A)
    n_moves = len(ACTION_DELTAS)
    order = (drawn[:, None] + np.arange(n_moves)[None]) % n_moves             # (M, A)
    allowed = allowed[rows, order]                                              # drawn first
    first = allowed.argmax(axis=1)
    return np.where(allowed.any(axis=1), order[rows[:, 0], first], drawn)


def _lowest_adc_targets(targets: np.ndarray, dcs: np.ndarray, adcs: np.ndarray,
                        free: np.ndarray) -> np.ndarray:
    """Restrict entire-DC agents' targets (B, N, X, Y) to the objects where their ADC is lowest."""
    entire = (dcs | ~free).all(axis=(-2, -1))                               # (B, N)
    masked = np.where(targets, adcs, np.inf)
    lowest = masked.min(axis=(-2, -1), keepdims=True)
    preferred = targets & (adcs == lowest)
    return np.where(entire[..., None, None], preferred, targets)


def window_sums(values: np.ndarray, radius: int) -> np.ndarray:
    """Sum of `values` over the (2 radius + 1)^2 window around every cell (zero off the map).

    Args:
        values: (M, X, Y) float.
    Returns:
        (M, X, Y) float64.
    """
    m, x, y = values.shape
    width = 2 * radius + 1
    padded = np.zeros((m, x + width, y + width))
    padded[:, radius + 1:radius + 1 + x, radius + 1:radius + 1 + y] = values
    padded = padded.cumsum(axis=1).cumsum(axis=2)
    return (padded[:, width:, width:] - padded[:, :-width, width:]
            - padded[:, width:, :-width] + padded[:, :-width, :-width])


class LocalScriptedPolicy:
    """local_greedy / local_adc_greedy / local_scout / local_adc_scout / local_adc_team_scout
    (module docstring): the networks' information plus a memory of what each agent saw when,
    and one waypoint per agent.

    The memory is per (environment, agent) and is started afresh by `reset()`, by a change of
    the batch shape, or for one agent when its position is not its last one or a neighbour of
    it (a new episode, a restarted sim).
    """

    def __init__(self, name: str, seed: int = 0, view_size: int = 7,
                 refill_steps: float = SCOUT_REFILL_STEPS):
        if name not in LOCAL_POLICIES:
            raise ValueError(f'unknown local scripted policy {name!r}; expected one of '
                             f'{list(LOCAL_POLICIES)}')
        if not refill_steps > 0:
            raise ValueError(f'refill_steps = {refill_steps!r}: expected > 0')
        self.name = name
        self.uses_adc = name.startswith('local_adc_')
        self.scouts = name.endswith('_scout')
        self.team = name == 'local_adc_team_scout'
        self.refill_steps = float(refill_steps)
        self.rng = np.random.default_rng(seed)
        self.radius = view_size // 2
        self.reset()

    def reset(self) -> None:
        self.last_seen = None        # (B, N, X, Y) int64 step each cell was last in view
        self.waypoint = None         # (B, N, 2) int64, -1: none
        self.last_position = None    # (B, N, 2)
        self.t = 0

    def _remember(self, positions: np.ndarray, shape: tuple[int, int],
                  shared: np.ndarray | None = None) -> None:
        """Advance the memory by one step; shared (B, N, X, Y) bool (team scout): where a
        teammate's view counts as the agent's own."""
        lead = positions.shape[:2]
        if self.last_seen is None or self.last_seen.shape != lead + shape:
            self.last_seen = np.full(lead + shape, -1, dtype=np.int64)
            self.waypoint = np.full(lead + (2,), -1, dtype=np.int64)
            self.last_position = positions.copy()
        jumped = np.abs(positions - self.last_position).sum(-1) > 1          # (B, N)
        self.last_seen[jumped] = -1
        self.waypoint[jumped] = -1
        self.last_position = positions.copy()
        self.t += 1
        window = self._window(positions, shape)
        if shared is not None:
            seen_by_others = (window.sum(axis=1, keepdims=True) - window) > 0  # (B, N, X, Y)
            window = window | (seen_by_others & shared)
        self.last_seen[window] = self.t

    def _window(self, positions: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """(B, N, X, Y) bool: the cells of each agent's local view."""
        xs = np.arange(shape[0])[None, None, :, None]
        ys = np.arange(shape[1])[None, None, None, :]
        return ((np.abs(xs - positions[..., 0, None, None]) <= self.radius)
                & (np.abs(ys - positions[..., 1, None, None]) <= self.radius))

    def work_areas(self, walls: np.ndarray, dcs: np.ndarray, adcs: np.ndarray | None):
        """(B, N, X, Y) bool: where each agent looks for objects (module docstring)."""
        free = ~walls
        areas = dcs & free
        if self.uses_adc:
            if adcs is None:
                raise ValueError(f'{self.name} needs the ADCs')
            adcs = np.asarray(adcs, dtype=np.float64)
            entire = (dcs | walls).all(axis=(-2, -1))                          # (B, N)
            lowest = np.where(free, adcs, np.inf).min(axis=(-2, -1), keepdims=True)
            open_area = free & (adcs <= lowest)
            areas = np.where(entire[..., None, None], open_area, areas)
        return areas

    def act(self, walls: np.ndarray, objects: np.ndarray, positions: np.ndarray,
            dcs: np.ndarray, adcs: np.ndarray | None = None) -> np.ndarray:
        """(B, N) actions; arguments as ScriptedPolicy.act (only the view of them is read)."""
        return self.choose(self.plan(walls, objects, positions, dcs, adcs)[0])

    def choose(self, cost: np.ndarray) -> np.ndarray:
        """(B, N, A) step costs of `plan` -> (B, N) int64 moves: the cheapest, ties at random,
        a random move where nothing is reachable."""
        lead = cost.shape[:2]
        cost = cost.reshape(-1, len(ACTION_DELTAS)) + self.rng.random(
            (lead[0] * lead[1], len(ACTION_DELTAS))) * 0.5                   # random ties
        fallback = self.rng.integers(len(ACTION_DELTAS), size=len(cost))
        stuck = cost.min(axis=1) >= _UNREACHED
        return np.where(stuck, fallback, cost.argmin(axis=1)).reshape(lead)

    def plan(self, walls: np.ndarray, objects: np.ndarray, positions: np.ndarray,
             dcs: np.ndarray, adcs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One decision's step costs; it advances the memory, so call it once per step (as
        `act`, which calls it).

        Args: as ScriptedPolicy.act.
        Returns:
            cost: (B, N, A) float64 path length to the agent's target (the nearest object of
                its area in view, else its waypoint) after each first step, _UNREACHED where
                the move leaves the map, hits a wall or reaches no target.
            sees_object: (B, N) bool, an object of the agent's area is in its view (its target
                is that object, not a waypoint).
        """
        walls = np.asarray(walls, dtype=bool)
        positions = np.asarray(positions, dtype=np.int64)
        dcs = np.asarray(dcs, dtype=bool)
        n_envs, n_agents, _ = positions.shape
        shape = walls.shape
        shared = None
        if self.team:
            shared = np.asarray(adcs) > 0                                     # (B, N, X, Y)
        self._remember(positions, shape, shared)
        window = self._window(positions, shape)                                # (B, N, X, Y)
        areas = self.work_areas(walls, dcs, adcs)
        seen = np.asarray(objects, dtype=bool)[:, None] & window & areas
        if self.team:
            b, n, x, y = np.nonzero(seen)           # the objects in view: few cells
            left = self._nearer_teammate(positions, b, n, np.stack([x, y], -1), areas) & \
                shared[b, n, x, y]
            seen[b[left], n[left], x[left], y[left]] = False
        has_object = seen.any(axis=(-2, -1))
        waypoints = self._waypoints(walls, positions, areas, window, ~has_object)
        targets = seen.copy()
        b, n = np.nonzero(~has_object & (waypoints[..., 0] >= 0))
        targets[b, n, waypoints[b, n, 0], waypoints[b, n, 1]] = True
        # Obstacles: walls and the other agents in the agent's view.
        env_index = np.arange(n_envs)[:, None]
        occupancy = np.zeros((n_envs,) + shape, dtype=bool)
        occupancy[env_index, positions[..., 0], positions[..., 1]] = True
        passable = ~walls[None, None] & ~(occupancy[:, None] & window)
        passable[env_index, np.arange(n_agents)[None], positions[..., 0],
                 positions[..., 1]] = True
        flat_positions = positions.reshape(-1, 2)
        dist = distance_to_targets(passable.reshape((-1,) + shape),
                                   targets.reshape((-1,) + shape), stop_at=flat_positions)
        neighbours = flat_positions[:, None, :] + ACTION_DELTAS[None]
        inside = ((neighbours >= 0) & (neighbours < shape)).all(-1)
        clipped = np.clip(neighbours, 0, np.array(shape) - 1)
        rows = np.arange(len(flat_positions))[:, None]
        cost = dist[rows, clipped[..., 0], clipped[..., 1]].astype(np.float64)
        cost[~inside] = _UNREACHED
        return cost.reshape(n_envs, n_agents, len(ACTION_DELTAS)), has_object

    def _nearer_teammate(self, positions: np.ndarray, b: np.ndarray, n: np.ndarray,
                         cells: np.ndarray, areas: np.ndarray) -> np.ndarray:
        """(M,) bool: whether a teammate in the view of agent n of environment b is strictly
        nearer (Chebyshev distance) to the cell (M, 2) than the agent and works it (its work
        area, areas (B, N, X, Y) bool, holds the cell)."""
        mine = positions[b, n]                                                # (M, 2)
        team = positions[b]                                                   # (M, N, 2)
        own = np.abs(cells - mine).max(-1)                                    # (M,)
        reach = np.abs(cells[:, None] - team).max(-1)                         # (M, N)
        in_view = np.abs(team - mine[:, None]).max(-1) <= self.radius        # (M, N)
        in_view[np.arange(len(b)), n] = False
        works_it = areas[b, :, cells[:, 0], cells[:, 1]]                      # (M, N)
        return (in_view & works_it & (reach < own[:, None])).any(-1)

    def _waypoints(self, walls, positions, areas, window, wanted) -> np.ndarray:
        """(B, N, 2) each agent's waypoint, re-picked where it is missing, reached, in view or
        outside the agent's work area (a scout re-picks every step); (-1, -1) where the area is
        unreachable."""
        wp = self.waypoint
        if self.scouts:
            repick = wanted
        else:
            b_all, n_all = np.indices(wp.shape[:2])
            has = wp[..., 0] >= 0
            safe = np.where(has[..., None], wp, 0)
            in_view = window[b_all, n_all, safe[..., 0], safe[..., 1]]
            in_area = areas[b_all, n_all, safe[..., 0], safe[..., 1]]
            repick = wanted & (~has | in_view | ~in_area)
        if repick.any():
            b, n = np.nonzero(repick)
            shape = walls.shape
            start = np.zeros((len(b),) + shape, dtype=bool)
            start[np.arange(len(b)), positions[b, n, 0], positions[b, n, 1]] = True
            passable = np.broadcast_to(~walls, start.shape)
            dist = distance_to_targets(passable, start).astype(np.float64)     # (M, X, Y)
            candidates = areas[b, n] & ~window[b, n] & (dist < _UNREACHED)
            if self.scouts:
                score = -self._scout_scores(b, n, areas, window, dist, candidates)
            else:
                oldest = np.where(candidates, self.last_seen[b, n], np.iinfo(np.int64).max)
                oldest_time = oldest.min(axis=(-2, -1), keepdims=True)
                score = np.where(candidates & (oldest == oldest_time), dist, np.inf)
            flat = score.reshape(len(b), -1)
            choice = flat.argmin(axis=1)
            found = np.isfinite(flat[np.arange(len(b)), choice])
            cells = np.stack(np.unravel_index(choice, shape), axis=-1)
            wp[b, n] = np.where(found[:, None], cells, -1)
        return wp

    def _scout_scores(self, b, n, areas, window, dist, candidates) -> np.ndarray:
        """(M, X, Y) gain / (path length + 1) of each candidate waypoint, -inf elsewhere
        (module docstring), for the M agents (b, n)."""
        last_seen = self.last_seen[b, n]
        age = np.where(last_seen < 0, np.inf, self.t - last_seen)
        value = -np.expm1(-age / self.refill_steps)            # 1 - exp(-age / refill)
        value = np.where(areas[b, n] & ~window[b, n], value, 0.0)
        gain = window_sums(value, self.radius)
        return np.where(candidates, gain / (dist + 1.0), -np.inf)


def make_scripted_policy(name: str, seed: int = 0, view_size: int = 7):
    """A scripted policy by name (SCRIPTED_POLICIES)."""
    if name in LOCAL_POLICIES:
        return LocalScriptedPolicy(name, seed, view_size)
    return ScriptedPolicy(name, seed)
