"""Preallocated replay ring buffer with compact storage, and plane tables for DC / ADC ids.

One slot holds one vector-environment step of one environment: the N agents' transitions.
For independent learners (one network per agent) agent i's buffer is column i, so each learner
keeps `capacity` transitions (the baseline's 100,000 per learner); a shared learner samples
(slot, agent) pairs from the union.

Storage per slot: local views as uint8 (the planes are 0/1), positions as int16, DC / ADC as
int32 ids into a `PlaneTable` (with the paper's DC set a batch holds at most 5 distinct DCs and
35 ADCs; the `rich` sampler adds new planes every round), the
action as uint8 and the reward as float32. The DC / ADC of s' equal those of s (DCs are fixed
within an episode), so they are stored once.
"""

from __future__ import annotations

import numpy as np
import torch


class PlaneTable:
    """Distinct (X, Y) planes, each with a small integer id (insertion order)."""

    def __init__(self, shape: tuple[int, int]):
        self.shape = tuple(shape)
        self._ids: dict[bytes, int] = {}
        self._planes: list[np.ndarray] = []
        self._tensor: torch.Tensor | None = None
        self._tensor_device = ''

    def __len__(self) -> int:
        return len(self._planes)

    def ids(self, planes: np.ndarray) -> np.ndarray:
        """Ids of planes (..., X, Y) (any numeric dtype; new planes are added) -> (...) int32."""
        planes = np.asarray(planes, dtype=np.float32)
        assert planes.shape[-2:] == self.shape, (planes.shape, self.shape)
        flat = planes.reshape(-1, *self.shape)
        out = np.empty(len(flat), dtype=np.int32)
        for k, plane in enumerate(flat):
            key = plane.tobytes()
            found = self._ids.get(key)
            if found is None:
                found = len(self._planes)
                if found >= np.iinfo(np.int32).max:
                    raise OverflowError('more than 2**31 - 1 distinct planes')
                self._ids[key] = found
                self._planes.append(plane.copy())
                self._tensor = None
            out[k] = found
        return out.reshape(planes.shape[:-2])

    def tensor(self, device='cpu') -> torch.Tensor:
        """(U, X, Y) float32 table (cached)."""
        # Keyed by the device as asked: torch.device('cuda') != a tensor's 'cuda:0', and a
        # re-upload per call would also defeat the learner's target-encoding cache.
        if self._tensor is None or self._tensor_device != str(device):
            stack = np.stack(self._planes) if self._planes else np.zeros((0,) + self.shape,
                                                                         np.float32)
            self._tensor = torch.from_numpy(stack).to(device)
            self._tensor_device = str(device)
        return self._tensor

    def compact(self, used_ids: np.ndarray) -> np.ndarray:
        """Keep only the planes whose ids are in `used_ids` (any shape), in id order, and
        return `remap` (len(self) before,) int32: old id -> new id (-1 where dropped).

        A sampler that draws new planes every round (train.dc_sampler 'rich') would grow the
        table without bound; the trainer compacts it to what the replay still references.
        """
        keep = np.unique(np.asarray(used_ids, dtype=np.int64).reshape(-1))
        remap = np.full(len(self._planes), -1, dtype=np.int32)
        remap[keep] = np.arange(len(keep), dtype=np.int32)
        planes = [self._planes[i] for i in keep]
        self.__init__(self.shape)
        for plane in planes:
            self.ids(plane)
        return remap

    def state_dict(self) -> dict:
        return {'shape': list(self.shape), 'planes': self.tensor('cpu').clone()}

    def load_state_dict(self, state: dict) -> None:
        self.__init__(tuple(state['shape']))
        for plane in state['planes'].numpy():
            self.ids(plane)


class ReplayBuffer:
    """Ring buffer of `capacity` slots, each the N agents' transitions of one env step."""

    FIELDS = ('local_view', 'next_local_view', 'positions', 'next_positions', 'dc_id',
              'adc_id', 'actions', 'rewards')

    def __init__(self, capacity: int, n_agents: int, n_channels: int, view_size: int):
        n, c, r = n_agents, n_channels, view_size
        self.capacity = capacity
        self.n_agents = n_agents
        self.local_view = np.zeros((capacity, n, c, r, r), dtype=np.uint8)
        self.next_local_view = np.zeros((capacity, n, c, r, r), dtype=np.uint8)
        self.positions = np.zeros((capacity, n, 2), dtype=np.int16)
        self.next_positions = np.zeros((capacity, n, 2), dtype=np.int16)
        self.dc_id = np.zeros((capacity, n), dtype=np.int32)
        self.adc_id = np.zeros((capacity, n), dtype=np.int32)
        self.actions = np.zeros((capacity, n), dtype=np.uint8)
        self.rewards = np.zeros((capacity, n), dtype=np.float32)
        self.pointer = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, local_view, positions, dc_id, adc_id, actions, rewards, next_local_view,
            next_positions) -> None:
        """Add M slots: local views (M, N, C, R, R), positions (M, N, 2), ids / actions /
        rewards (M, N). A time-limit end is not stored as terminal (there is none)."""
        m = len(actions)
        assert m <= self.capacity, (m, self.capacity)
        index = (self.pointer + np.arange(m)) % self.capacity
        self.local_view[index] = local_view
        self.next_local_view[index] = next_local_view
        self.positions[index] = positions
        self.next_positions[index] = next_positions
        self.dc_id[index] = dc_id
        self.adc_id[index] = adc_id
        self.actions[index] = actions
        self.rewards[index] = rewards
        self.pointer = int((self.pointer + m) % self.capacity)
        self.size = int(min(self.size + m, self.capacity))

    def sample(self, batch_size: int, n_members: int, rng: np.random.Generator,
               device='cpu') -> dict:
        """A batch laid out (G, b, ...) for G = n_members learners.

        G == N: member g gets b transitions of agent g (independent learners);
        G == 1: b transitions of random agents (shared parameters).
        Returns a dict of tensors: local_view / next_local_view (G, b, C, R, R) float32,
        positions / next_positions (G, b, 2) int64, dc_id / adc_id / actions (G, b) int64,
        rewards (G, b) float32.
        """
        assert self.size > 0, 'sampling from an empty replay buffer'
        g = n_members
        slots = rng.integers(0, self.size, size=(g, batch_size))
        if g == self.n_agents:
            agents = np.broadcast_to(np.arange(g)[:, None], (g, batch_size))
        elif g == 1:
            agents = rng.integers(0, self.n_agents, size=(1, batch_size))
        else:
            raise ValueError(f'{g} members for {self.n_agents} agents: expected N or 1')

        def take(array, dtype):
            return torch.from_numpy(np.ascontiguousarray(array[slots, agents])).to(
                device=device, dtype=dtype)

        return {
            'local_view': take(self.local_view, torch.float32),
            'next_local_view': take(self.next_local_view, torch.float32),
            'positions': take(self.positions, torch.int64),
            'next_positions': take(self.next_positions, torch.int64),
            'dc_id': take(self.dc_id, torch.int64),
            'adc_id': take(self.adc_id, torch.int64),
            'actions': take(self.actions, torch.int64),
            'rewards': take(self.rewards, torch.float32),
        }

    def remap_planes(self, dc_remap: np.ndarray, adc_remap: np.ndarray) -> None:
        """Rewrite the stored DC / ADC ids through PlaneTable.compact's remap arrays."""
        self.dc_id[:self.size] = dc_remap[self.dc_id[:self.size]]
        self.adc_id[:self.size] = adc_remap[self.adc_id[:self.size]]

    def state_dict(self) -> dict:
        """Everything, as tensors (for an exact resume; large)."""
        state = {name: torch.from_numpy(getattr(self, name)[:self.size].copy())
                 for name in self.FIELDS}
        state.update(capacity=self.capacity, pointer=self.pointer, size=self.size)
        return state

    def load_state_dict(self, state: dict) -> None:
        if state['capacity'] != self.capacity:
            raise ValueError(f"replay capacity {state['capacity']} != {self.capacity}")
        size = int(state['size'])
        for name in self.FIELDS:
            getattr(self, name)[:size] = state[name].numpy()
        self.pointer, self.size = int(state['pointer']), size
