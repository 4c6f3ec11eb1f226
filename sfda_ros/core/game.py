"""The object collection game (paper §III-B), batched over B environments x N agents.

Rules
-----
- Actions: 0 up (y + 1), 1 down (y - 1), 2 left (x - 1), 3 right (x + 1). No "stay" for
  policies; HOLD (-1) keeps an agent that did not act (a late robot) in place, as an obstacle.
- Rewards: r_o for collecting an object inside the agent's own DC (an object collected outside
  it still disappears and respawns, but earns r_m); r_c for a blocked move (wall or agent),
  which then does not happen; r_m otherwise. A collision replaces the step's reward, as in the
  baseline code.
- Objects: n_objects are kept in the world. A collected object respawns at once at a cell drawn
  uniformly from the object area cells that hold neither an object nor an agent.
- The episode ends after H = episode_steps steps. That is a time limit (truncation), not a
  terminal state: learners bootstrap through it.

Moves are resolved simultaneously and never put two agents in one cell:

1. A move into a wall or off the map is blocked.
2. When several agents move into the same cell, one of them, drawn uniformly at random, keeps
   its move and the others are blocked.
3. A move into a cell that holds an agent succeeds only if that agent leaves it this step
   (chains of agents moving in a line advance together). Agents that would pass through each
   other (a swap) or rotate around a cycle are all blocked.
Every blocked agent stays where it is and receives r_c.

Relation to the baseline code, which moves agents one at a time in a shuffled order and blocks a
move into any currently occupied cell: rules 1, 2 and the swap/cycle part of 3 give the same
outcomes as every shuffled order does (in a contest the first mover of a random order wins; in a
swap or cycle whoever moves first meets an occupied cell). A chain differs: the baseline lets a
follower advance only if the leader happened to move first; here it always advances, so the
outcome does not depend on an arbitrary order, as a fleet with cell reservations would behave.

Randomness: environment k draws from np.random.default_rng([seed, env_ids[k]]), so a batched
game is exactly B independent single games.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sfda_ros.core.config import GameConfig
from sfda_ros.core.dc import aggregate_adc, DCError
from sfda_ros.core.observation import local_views, Observation
from sfda_ros.core.world import World

ACTIONS = ('up', 'down', 'left', 'right')
ACTION_DELTAS = np.array([[0, 1], [0, -1], [-1, 0], [1, 0]], dtype=np.int64)
HOLD = -1
"""Not a policy action: the agent stays put without a collision (r_m). The ROS sim uses it for
an agent whose goal did not arrive in time; learned and scripted policies never choose it."""


class GameError(ValueError):
    """An invalid use of the game (bad actions, bad DCs, too many agents...)."""


@dataclass(frozen=True, eq=False)
class StepResult:
    """What happened in one step; arrays are (B, N) unless noted."""

    rewards: np.ndarray
    """float32, r_i of this step."""
    collected: np.ndarray
    """bool, the agent collected an object (inside or outside its DC)."""
    collected_in_dc: np.ndarray
    """bool, the agent collected an object inside its own DC (earned r_o)."""
    collided: np.ndarray
    """bool, the agent's move was blocked (wall or agent) and it earned r_c."""
    positions: np.ndarray
    """(B, N, 2) int64, positions after the step; a collection happened at this cell."""
    done: bool
    """True when the step reached the time limit H (truncation)."""


def action_between(start, goal) -> int | None:
    """The action that moves from cell `start` to the adjacent cell `goal`, else None."""
    delta = np.asarray(goal, dtype=np.int64) - np.asarray(start, dtype=np.int64)
    matches = np.flatnonzero((ACTION_DELTAS == delta).all(axis=1))
    return int(matches[0]) if len(matches) else None


class Game:
    """B independent object collection games with N agents each, stepped together."""

    def __init__(self, world: World, config: GameConfig = GameConfig(), n_envs: int = 1,
                 seed: int = 0, env_ids=None):
        if config.n_agents > len(world.start_cells):
            raise GameError(f'{config.n_agents} agents but map {world.name!r} has only '
                            f'{len(world.start_cells)} start cells')
        env_ids = list(range(n_envs)) if env_ids is None else [int(e) for e in env_ids]
        if len(env_ids) != n_envs or n_envs < 1:
            raise GameError(f'env_ids {env_ids} must list n_envs = {n_envs} ids')
        self._object_cells = np.flatnonzero(world.object_area)
        self.n_objects = config.n_objects if config.object_density <= 0 else \
            max(1, round(config.object_density * len(self._object_cells)))
        if self.n_objects > len(self._object_cells) - config.n_agents:
            raise GameError(f'{self.n_objects} objects do not fit in the '
                            f'{len(self._object_cells)} object cells of map {world.name!r}')
        self.world = world
        self.config = config
        self.n_envs = n_envs
        self.n_agents = config.n_agents
        self.walls = world.walls
        self.seed = seed
        self.env_ids = tuple(env_ids)
        self.rngs = [np.random.default_rng([seed, e]) for e in env_ids]
        shape = (n_envs, self.n_agents)
        self.positions = np.zeros(shape + (2,), dtype=np.int64)
        self.objects = np.zeros((n_envs,) + world.shape, dtype=bool)
        self.dcs = np.ones(shape + world.shape, dtype=bool)
        self._dc_planes = self._adc_planes = None
        self.t = 0
        self.episode = -1
        self.reset()

    # -- state ------------------------------------------------------------------------------

    def reset(self, dcs=None) -> None:
        """Start a new episode in every environment; `dcs` is (B, N, X, Y) (default entire)."""
        if dcs is not None:
            self.set_dcs(dcs)
        self.positions[:] = self.world.start_cells[:self.n_agents]
        self.objects[:] = False
        flat_objects = self.objects.reshape(self.n_envs, -1)
        occupied = self._flat(self.positions)
        for k, rng in enumerate(self.rngs):
            free = np.setdiff1d(self._object_cells, occupied[k])
            flat_objects[k, rng.choice(free, self.n_objects, replace=False)] = True
        self.t = 0
        self.episode += 1

    def set_dcs(self, dcs) -> None:
        """Assign DCs, (B, N, X, Y) or (N, X, Y) for every environment; takes effect at once."""
        dcs = np.asarray(dcs)
        expected = (self.n_envs, self.n_agents) + self.world.shape
        if dcs.shape == expected[1:]:
            dcs = np.broadcast_to(dcs, expected)
        if dcs.shape != expected:
            raise GameError(f'DCs have shape {dcs.shape}; expected {expected} (B, N, X, Y)')
        if dcs.dtype != bool and not np.isin(dcs, (0, 1)).all():
            raise DCError('DCs must be binary (0/1)')
        self.dcs[:] = dcs.astype(bool)
        self._dc_planes = self._adc_planes = None

    @property
    def adcs(self) -> np.ndarray:
        """(B, N, X, Y) float32, ADC_i = sum_{j != i} DC_j (cached until the DCs change)."""
        if self._adc_planes is None:
            self._adc_planes = aggregate_adc(self.dcs)
            self._adc_planes.setflags(write=False)
        return self._adc_planes

    @property
    def dc_planes(self) -> np.ndarray:
        """(B, N, X, Y) float32 DCs (cached until the DCs change)."""
        if self._dc_planes is None:
            self._dc_planes = self.dcs.astype(np.float32)
            self._dc_planes.setflags(write=False)
        return self._dc_planes

    @property
    def done(self) -> bool:
        """True once the episode reached H steps."""
        return self.t >= self.config.episode_steps

    def observe(self, dtype=np.float32) -> Observation:
        """Every agent's observation; DC / ADC planes are shared, read-only caches."""
        view = local_views(self.walls, self.objects, self.positions, self.config.view_size,
                           self.config.agent_channels, dtype=dtype)
        return Observation(local_view=view, positions=self.positions.copy(),
                           dc=self.dc_planes, adc=self.adcs)

    def _flat(self, cells: np.ndarray) -> np.ndarray:
        return cells[..., 0] * self.world.height + cells[..., 1]

    # -- dynamics ---------------------------------------------------------------------------

    def step(self, actions) -> StepResult:
        """Apply one joint action (B, N) in every environment."""
        if self.done:
            raise GameError(f'the episode ended after {self.t} steps; call reset()')
        actions = np.asarray(actions)
        if actions.shape != (self.n_envs, self.n_agents) or not np.issubdtype(
                actions.dtype, np.integer):
            raise GameError(f'actions must be integers of shape {(self.n_envs, self.n_agents)}'
                            f', got {actions.dtype} {actions.shape}')
        if ((actions < HOLD) | (actions >= len(ACTIONS))).any():
            raise GameError(f'actions must be in 0..{len(ACTIONS) - 1} {ACTIONS} (or HOLD = '
                            f'{HOLD} for an agent that did not act)')
        acting = actions != HOLD
        positions = self.positions
        x_size, y_size = self.world.shape
        if acting.all():
            target = positions + ACTION_DELTAS[actions]                     # (B, N, 2)
        else:
            target = positions + np.where(acting[..., None],
                                          ACTION_DELTAS[np.where(acting, actions, 0)], 0)
        inside = ((target >= 0) & (target < (x_size, y_size))).all(-1)
        clipped = np.clip(target, 0, (x_size - 1, y_size - 1))
        moving = acting & inside & ~self.walls[clipped[..., 0], clipped[..., 1]]
        target_flat = self._flat(clipped)
        others = ~np.eye(self.n_agents, dtype=bool)

        # Rule 2: a random winner per contested cell.
        same_target = ((target_flat[:, :, None] == target_flat[:, None, :])
                       & moving[:, :, None] & moving[:, None, :] & others)
        for env in np.flatnonzero(same_target.any(axis=(1, 2))):
            for cell in np.unique(target_flat[env][same_target[env].any(-1)]):
                claimants = np.flatnonzero(moving[env] & (target_flat[env] == cell))
                winner = claimants[self.rngs[env].integers(len(claimants))]
                moving[env, claimants[claimants != winner]] = False

        # Rule 3: a move into an occupied cell needs the occupant to leave (fixpoint over N).
        into_agent = target_flat[:, :, None] == self._flat(positions)[:, None, :]  # (B, i, j)
        into_free = ~into_agent.any(-1)
        proceeds = moving & into_free
        for _ in range(self.n_agents):
            grown = moving & (into_free | (into_agent & proceeds[:, None, :]).any(-1))
            if (grown == proceeds).all():
                break
            proceeds = grown
        collided = acting & ~proceeds
        new_positions = np.where(proceeds[..., None], target, positions)

        env_index = np.arange(self.n_envs)[:, None]
        nx, ny = new_positions[..., 0], new_positions[..., 1]
        collected = proceeds & self.objects[env_index, nx, ny]
        agent_index = np.arange(self.n_agents)[None, :]
        collected_in_dc = collected & self.dcs[env_index, agent_index, nx, ny]
        self.positions = new_positions
        self.objects[env_index, nx, ny] &= ~collected
        self._respawn(collected)

        cfg = self.config
        rewards = np.where(collided, cfg.reward_collision,
                           np.where(collected_in_dc, cfg.reward_object, cfg.reward_move))
        self.t += 1
        return StepResult(rewards=rewards.astype(np.float32), collected=collected,
                          collected_in_dc=collected_in_dc, collided=collided,
                          positions=new_positions.copy(), done=self.done)

    def _respawn(self, collected: np.ndarray) -> None:
        """Put one new object per collection on a free object cell of the same environment.

        A free cell is drawn uniformly: by rejection (draw an object-area cell, retry while it
        holds an object or an agent) when most cells are free, else from the list of free cells.
        """
        counts = collected.sum(axis=1)
        flat_objects = self.objects.reshape(self.n_envs, -1)
        occupied = self._flat(self.positions)
        cells = self._object_cells
        sparse = self.n_objects + self.n_agents <= len(cells) // 2
        for env in np.flatnonzero(counts):
            rng, objects_here, agents_here = self.rngs[env], flat_objects[env], occupied[env]
            if sparse:
                need = int(counts[env])
                while need:
                    cell = cells[rng.integers(len(cells))]
                    if not objects_here[cell] and cell not in agents_here:
                        objects_here[cell] = True
                        need -= 1
            else:
                free = np.setdiff1d(cells[~objects_here[cells]], agents_here, assume_unique=True)
                objects_here[rng.choice(free, counts[env], replace=False)] = True
