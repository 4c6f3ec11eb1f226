"""Privileged-teacher imitation (beyond the paper): labels, the aggregated dataset, the loss.

A full-state scripted teacher (`adc_greedy`: it sees every object, DC and ADC) labels each
state the student visits with the set of its best first moves; the student, the sfDA7 network
with the paper's observation (local view, position, DC, ADC), learns to rank one of them first
(DAgger: Ross et al. 2011; the large-margin loss of DQfD, Hester et al. 2018). The training loop
is `sfda_ros/training/imitate.py`.

Labels are sets, not single moves: on a grid several first moves are often equally short, and
forcing one of them at random would teach the student noise.

Teachers (imitation.teacher): `greedy` and `adc_greedy` label every state with their full-state
moves. Where no object of its area is in the student's view, those moves head for an object the
student cannot see: it can only learn their average over what it might be, and it dithers.
`hybrid_greedy` / `hybrid_adc_greedy` keep the full-state moves where an object of the area is
in view and otherwise label the exploration of local_greedy / local_adc_greedy (toward the
cell of the area seen least recently, a waypoint kept until reached): a walk the student can
follow from its own seen memory. `hybrid_scout` / `hybrid_adc_scout` explore as local_scout /
local_adc_scout instead (core/baselines.py), which re-plan every step from what was seen when,
so their labels are a function of the student's own inputs. `local_scout` / `local_adc_scout`
label every state with that script alone (the student's information only), and
`local_adc_team_scout` with the scout that also reads its teammates' positions (the teacher
of a student with `model.memory: team`, which keeps the same memory).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from sfda_ros.core.baselines import LocalScriptedPolicy, ScriptedPolicy
from sfda_ros.core.config import TEACHERS
from sfda_ros.core.guards import (foreign_object_moves, PERPENDICULAR, wall_moves,
                                  with_room_beside)
from sfda_ros.core.observation import seen_planes

UNLABELLED = 0
"""A label mask with no bit set: the teacher has no target (nothing reachable)."""


class HybridTeacher:
    """The full-state script where an object of the agent's area is in its view, the local
    script's exploration elsewhere (module docstring). It keeps the local script's memory of
    the visited states: `reset()` at every episode start, one `first_step_costs` per step.
    """

    PARTS = {'hybrid_greedy': ('greedy', 'local_greedy'),
             'hybrid_adc_greedy': ('adc_greedy', 'local_adc_greedy'),
             'hybrid_scout': ('greedy', 'local_scout'),
             'hybrid_adc_scout': ('adc_greedy', 'local_adc_scout')}
    """name: (the full-state script, the local script that explores)."""

    def __init__(self, name: str, seed: int = 0, view_size: int = 7):
        if name not in self.PARTS:
            raise ValueError(f'unknown hybrid teacher {name!r}; expected one of '
                             f'{list(self.PARTS)}')
        full, local = self.PARTS[name]
        self.name = name
        self.full = ScriptedPolicy(full, seed)
        self.local = LocalScriptedPolicy(local, seed + 1, view_size)
        self.rng = self.full.rng

    def reset(self) -> None:
        self.local.reset()

    def first_step_costs(self, walls, objects, positions, dcs, adcs=None) -> np.ndarray:
        """(B, N, A) step costs; arguments as ScriptedPolicy.act."""
        full = self.full.first_step_costs(walls, objects, positions, dcs, adcs)
        local, sees_object = self.local.plan(walls, objects, positions, dcs, adcs)
        return np.where(sees_object[..., None], full, local)


class LocalTeacher:
    """A local script (local_scout, local_adc_scout, local_adc_team_scout) as the teacher: its
    plan's step costs. `reset()` at every episode start, one `first_step_costs` per step (it
    keeps a memory)."""

    def __init__(self, name: str, seed: int = 0, view_size: int = 7):
        self.name = name
        self.local = LocalScriptedPolicy(name, seed, view_size)
        self.rng = self.local.rng

    def reset(self) -> None:
        self.local.reset()

    def first_step_costs(self, walls, objects, positions, dcs, adcs=None) -> np.ndarray:
        """(B, N, A) step costs; arguments as ScriptedPolicy.act."""
        return self.local.plan(walls, objects, positions, dcs, adcs)[0]


def make_teacher(name: str, seed: int = 0, view_size: int = 7):
    """A teacher by name (TEACHERS); `reset()` it at every episode start."""
    if name.startswith('hybrid_'):
        return HybridTeacher(name, seed, view_size)
    if name in ('local_scout', 'local_adc_scout', 'local_adc_team_scout'):
        return LocalTeacher(name, seed, view_size)
    if name not in TEACHERS:
        raise ValueError(f'unknown teacher {name!r}; expected one of {list(TEACHERS)}')
    return ScriptedPolicy(name, seed)


def teacher_labels(teacher: ScriptedPolicy | HybridTeacher | LocalTeacher, walls: np.ndarray,
                   objects: np.ndarray, positions: np.ndarray, dcs: np.ndarray,
                   adcs: np.ndarray, compliant: bool = False) -> np.ndarray:
    """The teacher's best first moves.

    Args: as ScriptedPolicy.act (walls (X, Y), objects (B, X, Y), positions (B, N, 2), dcs and
        adcs (B, N, X, Y)); compliant: label as compliant_costs leaves the costs.
    Returns:
        (B, N, A) bool: the moves whose path to the teacher's nearest target is shortest; all
        False where no target is reachable (the sample teaches nothing).
    """
    cost = teacher.first_step_costs(walls, objects, positions, dcs, adcs)
    if compliant:
        cost = compliant_costs(cost, walls, objects, positions, dcs)
    best = cost.min(axis=-1, keepdims=True)
    reachable = best < np.iinfo(np.int32).max
    return (cost == best) & reachable


def compliant_costs(cost: np.ndarray, walls: np.ndarray, objects: np.ndarray,
                    positions: np.ndarray, dcs: np.ndarray) -> np.ndarray:
    """The teacher's step costs with an object rule applied (imitation.compliant_labels): an
    instructed agent's moves onto an object outside its DC, where the object can be walked
    around (guards.with_room_beside: a free cell at right angles), become unreachable. Where that
    leaves no move that reaches the target, the step around it is labelled: the free,
    object-free moves at right angles to the best move (the scripts' BFS stops at the agent,
    so a longer move has no cost of its own to fall back on).

    The scripts head for their DC by the shortest path and take what lies on it: those
    objects earn the agent nothing and are taken from the agents whose DC they lie in. A
    student labelled this way learns the walk around them. The DC guard's own rule is milder:
    it never costs a step (core.guards), so the guard does not force the detours where the
    network does not take them.

    Args: cost (B, N, A) as first_step_costs (np.iinfo(np.int32).max: unreachable); the rest
        as teacher_labels.
    Returns:
        (B, N, A) float64.
    """
    unreached = float(np.iinfo(np.int32).max)
    walls = np.asarray(walls, dtype=bool)
    positions = np.asarray(positions)
    cost = np.asarray(cost, dtype=np.float64)
    into_walls = wall_moves(positions, walls)                                  # (B, N, A)
    onto_foreign = foreign_object_moves(positions, np.asarray(dcs, dtype=bool),
                                        np.asarray(objects, dtype=bool), walls)
    avoided = with_room_beside(onto_foreign, into_walls)
    kept = np.where(avoided, unreached, cost)
    lowest = cost.min(axis=-1, keepdims=True)
    best_avoided = avoided & (cost == lowest) & (lowest < unreached)
    open_moves = ~into_walls & ~onto_foreign
    beside = np.zeros_like(avoided)
    for move, sideways in enumerate(PERPENDICULAR):
        beside[..., sideways] |= best_avoided[..., move, None] & open_moves[..., sideways]
    around = np.where(beside, lowest + 1.0, unreached)
    still_reaches = (kept < unreached).any(axis=-1, keepdims=True)             # (B, N, 1)
    steps_around = beside.any(axis=-1, keepdims=True)
    return np.where(still_reaches, kept, np.where(steps_around, around, cost))


def pack_labels(best: np.ndarray) -> np.ndarray:
    """(..., A) bool -> (...) uint8 bit masks (bit a set: move a is one of the best)."""
    weights = (1 << np.arange(best.shape[-1])).astype(np.uint8)
    return (best.astype(np.uint8) * weights).sum(axis=-1).astype(np.uint8)


def unpack_labels(masks: torch.Tensor, n_actions: int) -> torch.Tensor:
    """(...) uint8 / int bit masks -> (..., A) bool."""
    bits = torch.arange(n_actions, device=masks.device)
    return (masks.long().unsqueeze(-1) >> bits) & 1 == 1


def imitation_loss(q_mean: torch.Tensor, best: torch.Tensor, kind: str = 'margin',
                   margin: float = 0.8) -> torch.Tensor:
    """Per-sample loss that is zero when one of the teacher's best moves leads.

    Args:
        q_mean: (b, A) the student's mean quantiles (its action values).
        best: (b, A) bool, at least one True per row.
        kind: 'margin': relu(max_{a not best} Q + margin - max_{a best} Q) (DQfD's margin with
            a set of expert moves); 'ce': -log sum_{a best} softmax(Q)_a.
    Returns:
        (b,) float.
    """
    if kind == 'margin':
        low = torch.finfo(q_mean.dtype).min
        top_best = q_mean.masked_fill(~best, low).amax(dim=-1)
        top_other = q_mean.masked_fill(best, low).amax(dim=-1)
        all_best = best.all(dim=-1)
        return torch.where(all_best, torch.zeros_like(top_best),
                           F.relu(top_other + margin - top_best))
    if kind == 'ce':
        log_p = F.log_softmax(q_mean, dim=-1)
        return -torch.logsumexp(log_p.masked_fill(~best, float('-inf')), dim=-1)
    raise ValueError(f"imitation loss {kind!r}: expected 'margin' or 'ce'")


TRANSITION_STORES = ('actions', 'rewards', 'stride', 'to_end')
"""What a dataset with transitions (imitation.td_weight > 0) keeps beside the labels."""


class LabelledStates:
    """Ring buffer of labelled agent-states (DAgger's aggregate), compact storage.

    Per sample: the local view (C, R, R) uint8, the position (2,) int16, DC and ADC ids (int32
    rows of the trainer's plane tables), the teacher's best moves as a uint8 bit mask and, for
    a student with a memory, its seen-memory ages (X, Y) uint8 (core.observation.SeenMemory;
    (2, X, Y) for model.memory 'both', core.observation.memory_planes_shape).

    With transitions (reward fine-tuning) every agent-state is kept, labelled or not, with the
    move taken (uint8), its reward (float32), `stride` (int32: how many slots on the same
    agent's next state lies; one step of a batch of games adds B x N samples) and `to_end`
    (int16: the agent's steps left in the episode; its last state, stored with to_end 0, has
    no transition of its own). A successor is newer than its state, so while a state is in the
    ring its successors are too.
    """

    def __init__(self, capacity: int, n_channels: int, view_size: int,
                 memory_shape: tuple[int, ...] | None = None, transitions: bool = False):
        self.capacity = int(capacity)
        self.memory = None if memory_shape is None else \
            np.zeros((capacity,) + tuple(memory_shape), np.uint8)
        self.local_view = np.zeros((capacity, n_channels, view_size, view_size), np.uint8)
        self.positions = np.zeros((capacity, 2), np.int16)
        self.dc_id = np.zeros(capacity, np.int32)
        self.adc_id = np.zeros(capacity, np.int32)
        self.labels = np.zeros(capacity, np.uint8)
        self.transitions = bool(transitions)
        if self.transitions:
            self.actions = np.zeros(capacity, np.uint8)
            self.rewards = np.zeros(capacity, np.float32)
            self.stride = np.zeros(capacity, np.int32)
            self.to_end = np.zeros(capacity, np.int16)
        self.cursor = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def _stores(self) -> tuple[str, ...]:
        names = ('local_view', 'positions', 'dc_id', 'adc_id', 'labels')
        names += ('memory',) if self.memory is not None else ()
        return names + (TRANSITION_STORES if self.transitions else ())

    def add(self, local_view, positions, dc_id, adc_id, labels, memory=None, actions=None,
            rewards=None, to_end: int | None = None) -> int:
        """Append M samples (leading axes are flattened); without transitions unlabelled ones
        are skipped.

        local_view (..., C, R, R), positions (..., 2), dc_id / adc_id / labels (...) and
        memory (..., X, Y) uint8 ages (a dataset with a memory) with the same leading axes.
        A dataset with transitions also takes actions and rewards (...) and to_end, the steps
        the episode has left after these states (0: the episode's last states; actions and
        rewards are then ignored); the M samples are one step of M agents, so the next call's
        M samples are their successors (stride M). A dataset without transitions ignores all
        three.
        Returns the number kept.
        """
        labels = np.asarray(labels, np.uint8).reshape(-1)
        keep = np.ones(labels.shape, bool) if self.transitions else labels != UNLABELLED
        arrays = [np.asarray(local_view).reshape(-1, *self.local_view.shape[1:])[keep],
                  np.asarray(positions).reshape(-1, 2)[keep],
                  np.asarray(dc_id).reshape(-1)[keep], np.asarray(adc_id).reshape(-1)[keep],
                  labels[keep]]
        if self.memory is not None:
            if memory is None:
                raise ValueError('this dataset keeps the seen memory: pass memory=')
            arrays.append(np.asarray(memory).reshape(-1, *self.memory.shape[1:])[keep])
        m = int(keep.sum())
        if self.transitions:
            if to_end is None or (to_end > 0 and (actions is None or rewards is None)):
                raise ValueError('this dataset keeps transitions: pass actions=, rewards= and '
                                 'to_end=')
            if m > self.capacity:
                raise ValueError(f'{m} samples of one step do not fit a capacity of '
                                 f'{self.capacity}')
            shape = labels.shape
            arrays += [np.zeros(shape, np.uint8) if to_end == 0 else
                       np.asarray(actions).reshape(-1).astype(np.uint8),
                       np.zeros(shape, np.float32) if to_end == 0 else
                       np.asarray(rewards, np.float32).reshape(-1),
                       np.full(shape, m, np.int32), np.full(shape, to_end, np.int16)]
        slots = (self.cursor + np.arange(m)) % self.capacity
        for name, values in zip(self._stores(), arrays):
            getattr(self, name)[slots] = values
        self.cursor = int((self.cursor + m) % self.capacity)
        self.size = min(self.capacity, self.size + m)
        return m

    def sample(self, batch_size: int, rng: np.random.Generator, device='cpu',
               group: int = 1, window: int = 0, memory_decay: float = 0.98) -> dict:
        """A random batch as tensors laid out for one shared network (G = 1, b, ...); with a
        memory, 'memory' holds its planes (seen_planes of the ages with memory_decay).

        group > 1: batch_size // group anchors are drawn uniformly, and each brings group - 1
        more samples with the same DC and ADC ids drawn from the `window` samples around it
        (one round's worth: the same agent's episode). The conditional streams then encode
        batch_size / group planes instead of up to batch_size, the cost of the batch falls by
        about a third and every sample is still drawn from the whole aggregate.
        """
        if group <= 1 or window <= 0:
            idx = rng.integers(0, self.size, size=batch_size)
        else:
            anchors = rng.integers(0, self.size, size=-(-batch_size // group))
            picks = []
            for anchor in anchors:
                lo, hi = max(0, anchor - window), min(self.size, anchor + window + 1)
                near = np.arange(lo, hi)
                same = near[(self.dc_id[lo:hi] == self.dc_id[anchor])
                            & (self.adc_id[lo:hi] == self.adc_id[anchor])]
                picks.append(anchor)
                picks.extend(rng.choice(same, group - 1))
            idx = np.asarray(picks[:batch_size])
        return self.gather(idx, memory_decay, device)

    def gather(self, idx: np.ndarray, memory_decay: float = 0.98, device='cpu') -> dict:
        """The samples idx (b,) as a batch for one shared network (G = 1, b, ...), as sample
        returns it: 'index' (b,) int64 is idx; with transitions, 'actions' (b,) int64 too."""
        def take(array, dtype):
            return torch.as_tensor(array[idx]).to(device=device, dtype=dtype).unsqueeze(0)
        batch = {'local_view': take(self.local_view, torch.float32),
                 'positions': take(self.positions, torch.int64),
                 'dc_id': take(self.dc_id, torch.int64), 'adc_id': take(self.adc_id, torch.int64),
                 'labels': take(self.labels, torch.uint8)[0], 'memory': None,
                 'index': np.asarray(idx, np.int64)}
        if self.memory is not None:
            planes = seen_planes(self.memory[idx], memory_decay)
            batch['memory'] = torch.from_numpy(planes).to(device).unsqueeze(0)
        if self.transitions:
            batch['actions'] = take(self.actions, torch.int64)[0]
        return batch

    def n_step(self, idx: np.ndarray, n: int, gamma: float) -> tuple[np.ndarray, ...]:
        """The n-step transitions from the samples idx (b,) of a dataset with transitions.

        The return is cut at the episode's end: m = min(n, to_end) steps.
        Returns:
            successor (b,) int64: the index of the state m steps on;
            returns (b,) float32: sum_{k < m} gamma^k r_{t+k};
            discount (b,) float32: gamma^m;
            valid (b,) bool: m >= 1 (False for an episode's last state, which has none).
        """
        if not self.transitions:
            raise ValueError('this dataset keeps no transitions (imitation.td_weight = 0)')
        idx = np.asarray(idx, np.int64)
        steps = np.minimum(int(n), self.to_end[idx].astype(np.int64))
        stride = self.stride[idx].astype(np.int64)
        returns = np.zeros(idx.shape, np.float64)
        for k in range(int(n)):
            on = k < steps
            returns += np.where(on, gamma ** k * self.rewards[(idx + k * stride)
                                                              % self.capacity], 0.0)
        successor = (idx + steps * stride) % self.capacity
        return (successor, returns.astype(np.float32),
                (gamma ** steps).astype(np.float32), steps >= 1)

    def oldest_first(self) -> None:
        """Reorder a full ring so that index 0 is the oldest sample and size - 1 the newest (as
        a ring that has not wrapped already is)."""
        if self.cursor and self.size == self.capacity:
            for name in self._stores():
                setattr(self, name, np.roll(getattr(self, name), -self.cursor, axis=0))
            self.cursor = 0

    def used_plane_ids(self) -> tuple[np.ndarray, np.ndarray]:
        """The DC and ADC ids the kept samples reference."""
        return self.dc_id[:self.size], self.adc_id[:self.size]

    def remap_planes(self, dc_remap: np.ndarray, adc_remap: np.ndarray) -> None:
        """Rewrite the ids after the plane tables were compacted (PlaneTable.compact)."""
        self.dc_id[:self.size] = dc_remap[self.dc_id[:self.size]]
        self.adc_id[:self.size] = adc_remap[self.adc_id[:self.size]]

    def state_dict(self) -> dict:
        n = self.size
        state = {'capacity': self.capacity, 'cursor': self.cursor, 'size': n}
        for name in self._stores():
            state[name] = torch.from_numpy(getattr(self, name)[:n].copy())
        return state

    def load_state_dict(self, state: dict) -> None:
        n = int(state['size'])
        if n > self.capacity:
            raise ValueError(f'the saved dataset holds {n} samples; capacity is {self.capacity}')
        if ('memory' in state) != (self.memory is not None):
            raise ValueError('the saved dataset and this one disagree on the seen memory')
        if ('rewards' in state) != self.transitions:
            raise ValueError('the saved dataset and this one disagree on transitions '
                             '(imitation.td_weight > 0 keeps them)')
        for name in self._stores():
            getattr(self, name)[:n] = state[name].numpy()
        self.size = n
        self.cursor = int(state['cursor']) % self.capacity if n == self.capacity else n
