"""How a network's choices are executed: the loop guard and the area guards, composed once.

Beyond the paper (its agents act purely greedy). `Execution` names the options; the policy
node's parameters of the same names take their defaults from NODE_EXECUTION and
`evaluate --node-defaults` plays it. `Guards` holds the guards' state for B x N agents and
returns, per decision, the moves the network may not take, layered in priority order
(core.loops.layered_avoid): with an area guard on, no move into a wall or off the map; then,
for a state a fleet_bridge asked about, no move it would refuse (taken_moves); then no
repeated blocked move and no step back in a 2-cycle; then the DC / gap guard
(core.dc_guard), lifted for `yield_steps` decisions after a move that another agent blocked;
then (DC guard) no step onto an object outside the agent's own DC where a move at right angles
is as good; then no move onto the last `loop_memory` cells (for a network with a seen memory
of its own only after a detected loop). A rule that would leave an agent no move is dropped
for that decision.

The object rule exists because an instructed agent on its way into its DC would otherwise pick
up the objects on its path: they earn it nothing and are taken from the agents whose area they
lie in (rects with an untrained network: 2-8 % of the guarded collections). It only chooses
among the moves the area rule allows: a move onto such an object is forbidden where a move at
right angles to it is allowed (no wall, inside the area, no step away from the DC) and holds
no such object; otherwise the object is taken. It used to come before the area rule and walk
round the object by a sideways step the area rule did not allow: on the corridors'
three_quadrants (procedural/1002), where the upper quadrants' agents cross the lower
quadrants' corridor, the default earned 109.6 that way, 124.8 now and 125.1 with no object
rule at all (docs/NOTES.md, stop 42).

The wall rule comes first and is never dropped (a move into a wall is always a wasted step and
a collision). It used to be part of the area rule only, so where the object rule dropped the
area rule, the agent could push walls: in a one-cell corridor whose only way on held a foreign
object, an agent pushed the corridor's walls for the rest of the episode (procedural/1004,
three_quadrants: -142 reward in one episode; docs/NOTES.md 2026-12-21).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sfda_ros.core.dc_guard import DCGuard, guard_areas
from sfda_ros.core.game import ACTION_DELTAS
from sfda_ros.core.loops import layered_avoid, LoopGuard


@dataclass(frozen=True)
class Execution:
    """The execution options of a network policy."""

    loop_guard: bool = True
    """No repeated blocked move, no step back in a 2-cycle, no move onto the last cells."""
    loop_memory: int = -1
    """Cells of the last this many positions the loop guard keeps the agent off.
    LOOP_MEMORY_AUTO (-1): MEMORYLESS_LOOP_MEMORY, and for a network with a seen memory of its
    own (model.memory) only after a detected loop (`for_network`)."""
    memory_on_loops: bool = False
    """The rule against the last loop_memory cells only for loop_memory decisions after a
    detected loop (a 2-cycle or a repeated blocked move), not always (core.loops.LoopGuard);
    set by for_network for a network with a seen memory."""
    dc_guard: bool = True
    """The shield: an instructed agent stays in its DC (in the spirit of nav2's keepout
    filter); from outside it, only moves that bring it closer."""
    gap_guard: bool = True
    """An uninstructed agent (DC entire) is held to the area no other agent's DC covers, when
    there is one."""
    yield_steps: int = 4
    """With an area guard on: after a move that did not happen though its cell is no wall
    (another agent stood there, or moved there first), the area rule is lifted for this many
    decisions, so the network may step aside. Held to shortest paths, two agents meeting head
    on in a one-cell passage otherwise step back and come again for the rest of an episode
    (the example facility, paper_biased: 127 blocked moves on two cells in one case's four
    episodes; docs/NOTES.md, stop 39). 0: the area rule always applies."""

    def for_network(self, has_memory: bool) -> 'Execution':
        """This execution with LOOP_MEMORY_AUTO resolved for a network with (or without) a
        seen memory of its own: MEMORYLESS_LOOP_MEMORY cells either way, and for a network
        with a memory only after a detected loop (memory_on_loops). The rule against the last
        cells stands in for that memory: always on, it keeps such a network off ways back it
        needs (models/sfda7_anymap.pt, default execution, the hall's three_quadrants: 231.0
        with it, 243.7 without); never on, the network loops where it used to be stopped
        (the selection map procedural/1003, three_quadrants: 130.1 with it, 111.4 without,
        loops from 0.1 to 37 steps an episode). After loops only: 243.8 and 131.1 (docs/
        NOTES.md, stop 42)."""
        if self.loop_memory != LOOP_MEMORY_AUTO:
            return self
        return dataclasses.replace(self, loop_memory=MEMORYLESS_LOOP_MEMORY,
                                   memory_on_loops=has_memory)


LOOP_MEMORY_AUTO = -1
MEMORYLESS_LOOP_MEMORY = 8
"""The loop memory of a network without a seen memory (the paper's inputs): it stops the
memoryless policies' walks back and forth over cells they just emptied."""
NODE_EXECUTION = Execution()
"""The policy node's defaults (its parameters loop_guard, loop_memory, dc_guard, gap_guard,
yield_steps); loop_memory LOOP_MEMORY_AUTO, resolved per network (Execution.for_network).
gap_guard on: with models/sfda7_teacher.pt it earned as much or more on every scenario family
of `compare` on the tuning seed 201 (pattern2 +7 %, pattern1 +3 %; docs/REPRODUCTION.md §10)."""
PAPER_EXECUTION = Execution(loop_guard=False, loop_memory=0, dc_guard=False, gap_guard=False)
"""The paper's pure greedy."""


def move_targets(positions: np.ndarray, shape: tuple[int, int]):
    """The cells each move from positions (..., 2) leads to: x, y (..., A) clipped to the
    map, and inside (..., A) bool (False: off the map)."""
    targets = positions[..., None, :] + ACTION_DELTAS                        # (..., A, 2)
    inside = ((targets >= 0) & (targets < shape)).all(-1)
    return (np.clip(targets[..., 0], 0, shape[0] - 1),
            np.clip(targets[..., 1], 0, shape[1] - 1), inside)


def wall_moves(positions: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """(..., A) bool: the moves from positions (..., 2) into a wall or off the map."""
    x, y, inside = move_targets(positions, walls.shape)
    return ~inside | walls[x, y]


def taken_moves(agent: int, positions: np.ndarray, walls: np.ndarray,
                reserved: np.ndarray) -> np.ndarray:
    """(A,) bool: the moves of `agent` that fleet_bridge refuses (core.fleet.FleetTracker):
    into a wall or off the map, onto another robot's cell (positions (N, 2)) or onto a
    reserved cell (reserved (K, 2): the driving robots' goals; cells off the map ignored).

    Beyond the game, where a move onto a cell its occupant leaves succeeds: a fleet's robots
    are not moved in lockstep, so the bridge refuses it and the robot waits (a hold). A policy
    asked by the bridge takes its best other move instead (no wait).
    """
    positions = np.asarray(positions, dtype=np.int64)
    occupied = np.array(walls, dtype=bool)
    others = np.delete(positions, agent, axis=0)
    occupied[others[:, 0], others[:, 1]] = True
    reserved = np.asarray(reserved, dtype=np.int64).reshape(-1, 2)
    inside = ((reserved >= 0) & (reserved < occupied.shape)).all(-1)
    occupied[reserved[inside, 0], reserved[inside, 1]] = True
    return wall_moves(positions[agent], occupied)


PERPENDICULAR = np.array([[2, 3], [2, 3], [0, 1], [0, 1]])
"""Per action (up, down, left, right), the two moves at right angles to it."""


def with_room_beside(foreign: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """(..., A) bool: the foreign-object moves `foreign` that can be walked around, those with
    a move at right angles that is neither `blocked` (..., A) nor foreign. blocked: the moves
    not available (into walls; for the guards also those the area rule forbids). In a
    corridor there is none: the object is taken rather than the agent turned back."""
    open_moves = ~blocked & ~foreign                                        # (..., A)
    return foreign & open_moves[..., PERPENDICULAR].any(-1)


def foreign_object_moves(positions: np.ndarray, dcs: np.ndarray, objects: np.ndarray,
                         walls: np.ndarray) -> np.ndarray:
    """(B, N, A) bool: for instructed agents (a DC other than entire), the moves onto a cell
    holding an object outside their own DC. positions (B, N, 2), dcs (B, N, X, Y), objects
    (B, X, Y)."""
    x, y, inside = move_targets(positions, walls.shape)
    env = np.arange(len(positions))[:, None, None]
    agent = np.arange(positions.shape[1])[None, :, None]
    instructed = ~(dcs | walls).all(axis=(-2, -1))                           # (B, N)
    foreign = objects[env, x, y] & ~dcs[env, agent, x, y] & inside
    return foreign & instructed[..., None]


class Guards:
    """The guards of `execution` for B x N agents on a map with `walls` (X, Y).

    The loop guard's history follows each agent across calls and starts afresh where an agent
    jumped (a new episode); `reset()` forgets it for all.
    """

    def __init__(self, execution: Execution, n_envs: int, n_agents: int, walls: np.ndarray):
        if execution.loop_guard and execution.loop_memory < 0:
            raise ValueError(f'loop_memory {execution.loop_memory}: resolve it for the network '
                             'first (Execution.for_network)')
        self.execution = execution
        self.loops = LoopGuard(n_envs, n_agents, execution.loop_memory,
                               execution.memory_on_loops) \
            if execution.loop_guard else None
        self.areas = DCGuard(walls) if execution.dc_guard or execution.gap_guard else None
        self.walls = np.asarray(walls, dtype=bool)
        self.yielding = np.zeros((n_envs, n_agents), dtype=np.int64)  # decisions left
        self.last_positions = self.last_actions = None

    @property
    def active(self) -> bool:
        return self.loops is not None or self.areas is not None

    def reset(self) -> None:
        if self.loops is not None:
            self.loops.reset()
        self.yielding[:] = 0
        self.last_positions = self.last_actions = None

    def _update_yielding(self, positions: np.ndarray) -> np.ndarray:
        """(B, N) bool: the agents whose area rule is lifted for this decision (yield_steps),
        counting a move that did not happen into a free cell since the last one."""
        if self.last_actions is not None and self.last_positions.shape == positions.shape:
            stayed = (positions == self.last_positions).all(-1) & (self.last_actions >= 0)
            x, y, inside = move_targets(positions, self.walls.shape)           # (B, N, A)
            free = inside & ~self.walls[x, y]
            action = np.clip(self.last_actions, 0, len(ACTION_DELTAS) - 1)[..., None]
            blocked_by_other = stayed & np.take_along_axis(free, action, -1)[..., 0]
            self.yielding[blocked_by_other] = self.execution.yield_steps
        self.last_positions = positions.copy()
        return self.yielding > 0

    def avoid(self, positions: np.ndarray, dcs: np.ndarray | None = None,
              adcs: np.ndarray | None = None,
              objects: np.ndarray | None = None,
              taken: np.ndarray | None = None) -> np.ndarray | None:
        """(B, N, A) bool moves not to take now, or None when no guard is on.

        positions (B, N, 2); dcs, adcs (B, N, X, Y) (needed by the area guards); objects
        (B, X, Y) bool (the DC guard's no-foreign-object rule; skipped when None); taken
        (B, N, A) bool, the moves a fleet refuses (taken_moves), layered right after the wall
        rule. Call once per decision, then `record` the actions taken.
        """
        hard = recent = in_area = foreign = into_walls = None
        positions = np.asarray(positions)
        if self.loops is not None:
            hard, recent = self.loops.avoid_parts(positions)
        if self.areas is not None:
            into_walls = wall_moves(positions, self.walls)
            area = guard_areas(dcs, adcs, self.walls, dc_guard=self.execution.dc_guard,
                               gap_guard=self.execution.gap_guard)
            in_area = self.areas.avoid(positions, area)
            if self.execution.yield_steps:
                in_area = in_area & ~self._update_yielding(positions)[..., None]
        if self.execution.dc_guard and objects is not None:
            blocked = into_walls if in_area is None else into_walls | in_area
            foreign = with_room_beside(
                foreign_object_moves(positions, np.asarray(dcs, dtype=bool),
                                     np.asarray(objects, dtype=bool), self.walls), blocked)
        return layered_avoid(into_walls, taken, hard, in_area, foreign, recent)

    def record(self, actions: np.ndarray) -> None:
        """The (B, N) actions taken after the last `avoid`."""
        if self.loops is not None:
            self.loops.record(actions)
        self.last_actions = np.asarray(actions, dtype=np.int64).copy()
        self.yielding = np.maximum(self.yielding - 1, 0)

    @property
    def guarded(self) -> int:
        """Decisions on which some guard forbade a move (loop and area guards counted apart)."""
        return (self.loops.guarded if self.loops is not None else 0) + \
            (self.areas.guarded if self.areas is not None else 0)
