"""Loops of greedy play: counting them, and an opt-in guard that breaks them.

A greedy policy on a state that does not change repeats its action: an agent pushing into a
wall stays where it is, sees almost the same state, and pushes again (r_c = -1 per step);
two cells whose best moves point at each other make a 2-cycle. Both are counted by
`LoopCounter` (per agent, in the evaluator's figures).

`LoopGuard` is the "detected-loop fallback" (a departure from the paper's pure greedy, off by
default): per agent it remembers its last four positions and its last move, and forbids
 - the move that was just blocked from the cell the agent is still on, and
 - in a 2-cycle (p_t = p_{t-2}, p_{t-1} = p_{t-3}, p_t != p_{t-1}) the move back to p_{t-1};
the agent then takes its best allowed action. With `memory` M it also forbids the moves onto
the last M cells: always, or with `on_loops` only for M decisions after one of the two loops
above was detected (a network with a seen memory of its own, core.guards.Execution). A
position that is not the last one or a neighbour of it (a new episode, a teleport) starts the
history afresh.
"""

from __future__ import annotations

import numpy as np

from sfda_ros.core.game import ACTION_DELTAS

HISTORY = 4


def _move_index(start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """(..., 2), (..., 2) -> (...) index of the action from start to goal, -1 if none."""
    delta = goal - start
    hits = (ACTION_DELTAS[None] == delta.reshape(-1, 1, 2)).all(axis=2)     # (M, A)
    out = np.where(hits.any(axis=1), hits.argmax(axis=1), -1)
    return out.reshape(delta.shape[:-1])


def _pushed(history: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """history (..., L, 2) with `positions` (..., 2) appended as the newest, oldest dropped."""
    return np.concatenate([history[..., 1:, :], positions[..., None, :]], axis=-2)


def _two_cycle(h: np.ndarray) -> np.ndarray:
    """(...) bool: the last four positions h (..., 4, 2) go back and forth between two cells
    (p_t = p_{t-2}, p_{t-1} = p_{t-3}, p_t != p_{t-1})."""
    return (h[..., 3, :] == h[..., 1, :]).all(-1) & (h[..., 2, :] == h[..., 0, :]).all(-1) & \
        (h[..., 3, :] != h[..., 2, :]).any(-1)


class LoopGuard:
    """Forbids the moves that keep a greedy agent in a loop; state for (B, N) agents."""

    def __init__(self, n_envs: int, n_agents: int, memory: int = 0, on_loops: bool = False):
        self.shape = (n_envs, n_agents)
        self.memory = int(memory)
        self.on_loops = on_loops    # the memory rule only for `memory` decisions after a loop
        self.length = max(HISTORY, self.memory + 1)
        self.reset()

    def reset(self) -> None:
        self.history = np.zeros(self.shape + (self.length, 2), dtype=np.int64)  # newest last
        self.valid = np.zeros(self.shape, dtype=np.int64)
        self.last_action = np.full(self.shape, -1, dtype=np.int64)
        self.loop_left = np.zeros(self.shape, dtype=np.int64)
        self.guarded = 0            # decisions where a move was forbidden

    def avoid(self, positions: np.ndarray) -> np.ndarray:
        """Take the current positions (B, N, 2); return the forbidden moves (B, N, A) bool."""
        hard, recent = self.avoid_parts(positions)
        return hard | recent

    def avoid_parts(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """As `avoid`, in two (B, N, A) bool parts: (the repeated blocked move and the step back
        in a 2-cycle, the moves onto the last `memory` cells), for `layered_avoid`."""
        positions = np.asarray(positions, dtype=np.int64)
        last = self.history[..., -1, :]
        jumped = (self.valid > 0) & (np.abs(positions - last).sum(axis=-1) > 1)
        self.valid[jumped] = 0
        self.last_action[jumped] = -1
        self.loop_left[jumped] = 0
        blocked = (self.valid > 0) & (self.last_action >= 0) & \
            (positions == last).all(axis=-1)
        self.history = _pushed(self.history, positions)
        self.valid = np.minimum(self.valid + 1, self.length)
        avoid = np.zeros(self.shape + (len(ACTION_DELTAS),), dtype=bool)
        env, agent = np.nonzero(blocked)
        avoid[env, agent, self.last_action[env, agent]] = True
        recent_cells = np.zeros_like(avoid)
        if self.memory:
            # also: no move onto a cell of the last `memory` positions
            targets = positions[..., None, :] + ACTION_DELTAS                 # (B, N, A, 2)
            recent = self.history[..., -self.memory - 1:-1, :]                # (B, N, M, 2)
            seen = (targets[..., :, None, :] == recent[..., None, :, :]).all(-1)
            slots = np.arange(self.memory)[::-1] < (self.valid[..., None] - 1)
            recent_cells = (seen & slots[..., None, :]).any(-1)
        h = self.history[..., -HISTORY:, :]
        cycling = (self.valid >= HISTORY) & _two_cycle(h)
        back = _move_index(h[..., 3, :], h[..., 2, :])
        env, agent = np.nonzero(cycling & (back >= 0))
        avoid[env, agent, back[env, agent]] = True
        if self.on_loops:
            self.loop_left = np.where(cycling | blocked, self.memory,
                                      np.maximum(self.loop_left - 1, 0))
            recent_cells &= (self.loop_left > 0)[..., None]
        self.guarded += int((avoid | recent_cells).any(axis=-1).sum())
        return avoid, recent_cells

    def record(self, actions: np.ndarray) -> None:
        """The actions (B, N) taken after the last `avoid` call."""
        self.last_action = np.asarray(actions, dtype=np.int64).copy()


def layered_avoid(*masks):
    """(..., A) bool: the avoid masks (each (..., A) bool or None) applied in priority order,
    each only where it still leaves a move (an agent whose first mask forbids everything is
    not constrained: greedy_actions drops such a mask)."""
    out = None
    for mask in masks:
        if mask is None:
            continue
        if out is None:
            out = mask
            continue
        both = out | mask
        out = np.where(both.all(axis=-1, keepdims=True), out, both)
    return out


class LoopCounter:
    """Counts, per agent, the steps spent in wall pushes and in 2-cycles.

    A wall-push step: the move is blocked, and the agent's previous move was blocked on the
    same cell too. A 2-cycle step: p_t = p_{t-2}, p_{t-1} = p_{t-3}, p_t != p_{t-1}, with no
    object collected at t or t-1 (going back and forth over collected objects is no loop).
    """

    def __init__(self, positions: np.ndarray):
        positions = np.asarray(positions, dtype=np.int64)
        self.history = np.repeat(positions[..., None, :], HISTORY, axis=-2)  # newest last
        self.steps = 0
        self.prev_blocked = np.zeros(positions.shape[:-1], dtype=bool)
        self.prev_collected = np.zeros(positions.shape[:-1], dtype=bool)
        self.wall_push_steps = np.zeros(positions.shape[:-1], dtype=np.int64)
        self.cycle_steps = np.zeros(positions.shape[:-1], dtype=np.int64)

    def update(self, positions: np.ndarray, collided: np.ndarray,
               collected: np.ndarray) -> None:
        """After a step: positions (B, N, 2), collided and collected (B, N) bool."""
        positions = np.asarray(positions, dtype=np.int64)
        same_cell = (positions == self.history[..., -1, :]).all(-1)
        self.wall_push_steps += collided & self.prev_blocked & same_cell
        self.history = _pushed(self.history, positions)
        self.steps += 1
        if self.steps >= HISTORY - 1:
            self.cycle_steps += _two_cycle(self.history) & ~collected & ~self.prev_collected
        self.prev_blocked = np.asarray(collided, dtype=bool)
        self.prev_collected = np.asarray(collected, dtype=bool)
