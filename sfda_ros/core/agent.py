"""Acting (epsilon-greedy over quantile means) and learning (IQN updates), kept apart.

`act` / `greedy_policy_actions` only read a network; `Learner` owns the online and target
networks and the optimizer. Independent learners (the paper: one network per agent) are one
ensemble network with G = N members, member i fed only agent i's experience, each member's
gradient clipped on its own and Adam being element-wise, so the members learn exactly as N
separate learners would. `learner.shared_params` uses one network (G = 1) for all agents.

Layouts: the game gives (B, N, ...); networks take (G, b, ...). `to_members` maps one to the
other: independent -> (N, B, ...) (agent i -> member i), shared -> (1, B * N, ...).
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from sfda_ros.core.config import Config
from sfda_ros.core.iqn import greedy_actions, iqn_target, quantile_huber_loss, select_taken
from sfda_ros.core.model import build_model, EncodedPlanes, Planes, SfdaNet

# The target network's DC / ADC encodings of the whole plane table are cached between syncs
# while the tables are this small (the paper's DC set); above it each batch encodes its own.
TARGET_CACHE_MAX_PLANES = 512


def to_members(array: torch.Tensor, n_members: int) -> torch.Tensor:
    """(B, N, ...) -> (G, b, ...): (N, B, ...) if G == N, else (1, B * N, ...)."""
    b, n = array.shape[:2]
    if n_members == n:
        return array.transpose(0, 1)
    assert n_members == 1, (n_members, n)
    return array.reshape(1, b * n, *array.shape[2:])


def from_members(array: torch.Tensor, b: int, n: int) -> torch.Tensor:
    """Inverse of to_members: (G, b, ...) -> (B, N, ...)."""
    if array.shape[0] == n and array.shape[1] == b:
        return array.transpose(0, 1)
    return array.reshape(b, n, *array.shape[2:])


@torch.inference_mode()
def greedy_policy_actions(net: SfdaNet, local_view: torch.Tensor, positions: torch.Tensor,
                          dc, adc, n_quantiles: int,
                          generator: torch.Generator | None = None,
                          avoid: torch.Tensor | None = None,
                          memory: torch.Tensor | None = None, walls=None) -> torch.Tensor:
    """argmax_a mean_k Z_tau_k(s, a) for inputs already laid out (G, b, ...) -> (G, b);
    `avoid` (G, b, A) bool masks actions out (iqn.greedy_actions); `memory` (G, b, X, Y) the
    seen-memory planes of a model with model.memory; `walls` the wall planes (dense or Planes)
    of a model with model.map_stream."""
    g, b = local_view.shape[:2]
    taus = torch.rand(g, b, n_quantiles, generator=generator, device=local_view.device)
    return greedy_actions(net(local_view, positions, dc, adc, taus, memory=memory,
                              walls=walls), avoid)


def act(net: SfdaNet, local_view: np.ndarray, positions: np.ndarray, dc, adc,
        epsilon: float, n_quantiles: int, rng: np.random.Generator,
        generator: torch.Generator | None = None, device='cpu',
        avoid: np.ndarray | None = None, memory: np.ndarray | None = None,
        walls: np.ndarray | None = None) -> np.ndarray:
    """Epsilon-greedy joint action, batched over all B * N agents.

    Args:
        net: G = N (independent) or G = 1 (shared) members.
        local_view: (B, N, C, R, R) (uint8 or float).
        positions: (B, N, 2) int.
        dc, adc: Planes(table (U, X, Y), index (B, N)) or dense (B, N, X, Y) arrays
            (adc may be None for sfda6).
        epsilon: probability of a uniformly random action, per agent.
        n_quantiles: K, tau samples averaged for the greedy action.
        rng: draws the exploration; generator: draws the taus.
        avoid: optional (B, N, A) bool, greedy actions not to take (core/loops.py).
        memory: (B, N, X, Y) seen-memory planes (models with model.memory), else None.
        walls: (X, Y) bool walls of the map (models with model.map_stream), else None.
    Returns:
        (B, N) int64 actions.
    """
    b, n = local_view.shape[:2]
    g = net.n_members

    def prep(x, dtype):
        return to_members(torch.as_tensor(x).to(device=device, dtype=dtype), g)

    def prep_planes(p):
        if p is None:
            return None
        if isinstance(p, Planes):
            return Planes(p.table.to(device), prep(p.index, torch.int64))
        return prep(p, torch.float32)

    explore = rng.random((b, n)) < epsilon
    random_actions = rng.integers(0, net.n_actions, size=(b, n))
    if explore.all():
        return random_actions
    greedy = greedy_policy_actions(net, prep(local_view, torch.float32),
                                   prep(positions, torch.int64), prep_planes(dc),
                                   prep_planes(adc), n_quantiles, generator,
                                   None if avoid is None else prep(avoid, torch.bool),
                                   None if memory is None else prep(memory, torch.float32),
                                   wall_planes(walls, g, b * n // g, device)
                                   if net.has_map else None)
    greedy = from_members(greedy, b, n).cpu().numpy()
    return np.where(explore, random_actions, greedy)


def wall_planes(walls: np.ndarray | None, n_members: int, batch: int, device='cpu') -> Planes:
    """The one wall plane (X, Y) of a map as Planes for (G, b) samples (model.map_stream)."""
    if walls is None:
        raise ValueError('a model with model.map_stream needs the map walls')
    table = torch.as_tensor(np.asarray(walls, dtype=np.float32), device=device).unsqueeze(0)
    return Planes(table, torch.zeros(n_members, batch, dtype=torch.int64, device=device))


class Learner:
    """Online + target network, Adam, and the IQN update of one (ensemble) learner."""

    def __init__(self, config: Config, grid_shape: tuple[int, int], n_local_channels: int,
                 device='cpu'):
        self.config = config
        self.device = torch.device(device)
        lc = config.learner
        self.online = build_model(config, grid_shape, n_local_channels).to(self.device)
        self.target = copy.deepcopy(self.online).requires_grad_(False)
        precision = getattr(config.train, 'matmul_precision', 'float32')
        self.online.set_matmul_precision(precision)
        self.target.set_matmul_precision(precision)
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=lc.lr, eps=lc.adam_eps)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(int(config.train.seed) + 1)
        self.updates = 0
        self._target_planes = None   # target's DC / ADC stream outputs, valid until a sync

    @property
    def n_members(self) -> int:
        return self.online.n_members

    def sync_target(self) -> None:
        """Hard copy online -> target."""
        self.target.load_state_dict(self.online.state_dict())
        self._target_planes = None

    def forget_target_planes(self) -> None:
        """Drop the cached target encodings (the plane tables were rewritten)."""
        self._target_planes = None

    def _encoded_target_planes(self, dc_table, adc_table):
        """The target network's DC / ADC encodings of every table plane (cached: exact, the
        target's weights only change at a sync)."""
        key = (dc_table.data_ptr(), len(dc_table), adc_table.data_ptr(), len(adc_table))
        if self._target_planes is None or self._target_planes[0] != key:
            with torch.no_grad():
                dc = self.target.encode_planes('dc', dc_table)
                adc = self.target.encode_planes('adc', adc_table) \
                    if self.target.kind == 'sfda7' and len(adc_table) else None
            self._target_planes = (key, dc, adc)
        return self._target_planes[1:]

    def _taus(self, g: int, b: int, t: int) -> torch.Tensor:
        return torch.rand(g, b, t, generator=self.generator, device=self.device)

    def update(self, batch: dict, dc_table: torch.Tensor, adc_table: torch.Tensor) -> float:
        """One gradient step on a replay batch laid out (G, b, ...); returns the loss.

        The loss of each member is the mean over its b transitions of the quantile Huber
        loss; the total is their sum, so a member's gradient is its own. Every transition
        bootstraps (no terminal states: the time limit is a truncation).
        """
        lc = self.config.learner
        online, target = self.online, self.target
        g, b = batch['actions'].shape
        dc = Planes(dc_table, batch['dc_id'])
        adc = Planes(adc_table, batch['adc_id']) if online.kind == 'sfda7' else None
        with torch.no_grad():
            next_inputs = (batch['next_local_view'], batch['next_positions'], dc, adc)
            if len(dc_table) + len(adc_table) <= TARGET_CACHE_MAX_PLANES:
                dc_vectors, adc_vectors = self._encoded_target_planes(dc_table, adc_table)
                target_inputs = (batch['next_local_view'], batch['next_positions'],
                                 EncodedPlanes(dc_vectors, batch['dc_id']),
                                 None if adc is None else EncodedPlanes(adc_vectors,
                                                                        batch['adc_id']))
            else:   # many planes (rich DCs): encoding the batch's own is cheaper
                target_inputs = next_inputs
            taus_next = self._taus(g, b, lc.n_target_quantiles)
            next_target = target(*target_inputs, taus_next)                # (G, b, N', A)
            if lc.double_dqn:
                taus_select = self._taus(g, b, lc.n_action_quantiles)
                next_actions = greedy_actions(online(*next_inputs, taus_select))
            else:
                next_actions = greedy_actions(next_target)
            targets = iqn_target(batch['rewards'].reshape(-1),
                                 next_target.reshape(g * b, *next_target.shape[2:]),
                                 next_actions.reshape(-1), lc.gamma)       # (G*b, N')
        taus = self._taus(g, b, lc.n_quantiles)
        quantiles = online(batch['local_view'], batch['positions'], dc, adc, taus)
        taken = select_taken(quantiles.reshape(g * b, *quantiles.shape[2:]),
                             batch['actions'].reshape(-1))                 # (G*b, N)
        per_transition = quantile_huber_loss(taken, targets, taus.reshape(g * b, -1),
                                             lc.kappa, reduce=False)
        loss = per_transition.view(g, b).mean(dim=1).sum()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        clip_grad_norm_per_member(self.online, lc.grad_clip)
        self.optimizer.step()
        self.updates += 1
        return float(loss.detach()) / g

    def state_dict(self) -> dict:
        return {'online': self.online.state_dict(), 'target': self.target.state_dict(),
                'optimizer': self.optimizer.state_dict(), 'generator': self.generator.get_state(),
                'updates': self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.online.load_state_dict(state['online'])
        self.target.load_state_dict(state['target'])
        self.optimizer.load_state_dict(state['optimizer'])
        self.generator.set_state(state['generator'])
        self.updates = int(state['updates'])
        self._target_planes = None


def clip_grad_norm_per_member(net: SfdaNet, max_norm: float) -> torch.Tensor:
    """Clip each ensemble member's gradient to `max_norm` on its own; returns (G,) norms."""
    grads = [p.grad for p in net.parameters() if p.grad is not None]
    g = net.n_members
    norms_sq = torch.zeros(g, device=grads[0].device)
    for grad in grads:
        norms_sq += grad.reshape(g, -1).pow(2).sum(dim=1)
    norms = norms_sq.sqrt()
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for grad in grads:
        grad.mul_(scale.view(g, *([1] * (grad.dim() - 1))))
    return norms
