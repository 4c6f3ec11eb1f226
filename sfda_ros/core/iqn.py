"""Implicit quantile network (IQN) math as pure functions (Dabney et al. 2018; pfrl's shape).

Every function documents and asserts the shapes it takes. Names:
  B  batch (transitions), T / T' quantile samples (tau), A actions, n cosine basis functions.

Time limit: the object collection game has no terminal state; its `done` at t = H is a
*truncation*. A truncated transition is bootstrapped like any other, so the trainer passes
`terminal = False` everywhere (the argument exists for games that do end).
"""

from __future__ import annotations

import math

import torch


def cosine_basis_functions(taus: torch.Tensor, n_cosines: int) -> torch.Tensor:
    """cos(pi * i * tau) for i = 1..n (pfrl / Dopamine convention).

    Args:
        taus: (..., T) quantile fractions in [0, 1].
        n_cosines: n, number of basis functions.
    Returns:
        (..., T, n) float tensor.
    """
    assert n_cosines >= 1, n_cosines
    i_pi = torch.arange(1, n_cosines + 1, dtype=taus.dtype, device=taus.device) * math.pi
    out = torch.cos(taus.unsqueeze(-1) * i_pi)
    assert out.shape == taus.shape + (n_cosines,)
    return out


def huber(u: torch.Tensor, kappa: float = 1.0) -> torch.Tensor:
    """Element-wise Huber function: 0.5 u^2 if |u| <= kappa else kappa (|u| - 0.5 kappa)."""
    abs_u = u.abs()
    return torch.where(abs_u <= kappa, 0.5 * u * u, kappa * (abs_u - 0.5 * kappa))


def quantile_huber_loss(quantiles: torch.Tensor, targets: torch.Tensor, taus: torch.Tensor,
                        kappa: float = 1.0, reduce: bool = True) -> torch.Tensor:
    """Quantile Huber loss of IQN (eq. 10 of the IQN paper).

    rho(u) = |tau - 1{u < 0}| * huber(u) / kappa with u = target_j - quantile_i, summed over
    the online samples i, averaged over the target samples j, then over the batch.

    Args:
        quantiles: (B, T) predicted Z_tau_i(s, a) of the taken action.
        targets: (B, T') target samples r + gamma Z_tau'_j(s', a*) (no gradient flows).
        taus: (B, T) the tau_i used for `quantiles`.
        kappa: Huber threshold (> 0).
        reduce: True -> scalar mean over the batch; False -> (B,) per-transition loss.
    Returns:
        () or (B,) tensor.
    """
    assert quantiles.dim() == 2 and targets.dim() == 2, (quantiles.shape, targets.shape)
    assert taus.shape == quantiles.shape, (taus.shape, quantiles.shape)
    assert targets.shape[0] == quantiles.shape[0], (targets.shape, quantiles.shape)
    assert kappa > 0, kappa
    u = targets.detach().unsqueeze(1) - quantiles.unsqueeze(2)        # (B, T, T')
    weight = (taus.unsqueeze(2) - (u.detach() < 0).to(u.dtype)).abs()  # (B, T, T')
    elementwise = weight * huber(u, kappa) / kappa                      # (B, T, T')
    per_transition = elementwise.mean(dim=2).sum(dim=1)                 # (B,)
    assert per_transition.shape == quantiles.shape[:1]
    return per_transition.mean() if reduce else per_transition


def greedy_actions(quantiles: torch.Tensor, avoid: torch.Tensor | None = None) -> torch.Tensor:
    """argmax_a of the mean over quantile samples.

    Args:
        quantiles: (..., T, A).
        avoid: optional (..., A) bool, actions not to take (core/loops.py LoopGuard); where
            every action is avoided, none is.
    Returns:
        (...) int64 actions.
    """
    assert quantiles.dim() >= 2, quantiles.shape
    values = quantiles.mean(dim=-2)
    if avoid is not None:
        avoid = avoid & ~avoid.all(dim=-1, keepdim=True)
        values = values.masked_fill(avoid, float('-inf'))
    return values.argmax(dim=-1)


def iqn_target(rewards: torch.Tensor, next_target_quantiles: torch.Tensor,
               next_actions: torch.Tensor, gamma: float | torch.Tensor,
               terminal: torch.Tensor | None = None) -> torch.Tensor:
    """IQN target r + gamma (1 - terminal) Z_target(s', a*; tau'_j).

    With double DQN, `next_actions` a* come from the online network
    (`greedy_actions(online(s'))`); without it, from the target network itself.
    Time-limit truncation is NOT terminal: pass terminal=None / False for it.

    Args:
        rewards: (B,) float.
        next_target_quantiles: (B, T', A) target network at s'.
        next_actions: (B,) int64 a*.
        gamma: discount in [0, 1), or (B,) per transition (an n-step return: gamma^n, the
            n cut short at an episode's end).
        terminal: (B,) bool or None (None: no terminal states).
    Returns:
        (B, T') targets (no gradient).
    """
    b, t_prime, n_actions = next_target_quantiles.shape
    assert rewards.shape == (b,), (rewards.shape, b)
    assert next_actions.shape == (b,), (next_actions.shape, b)
    if isinstance(gamma, torch.Tensor):
        assert gamma.shape == (b,), (gamma.shape, b)
        gamma = gamma.unsqueeze(1)
    index = next_actions.view(b, 1, 1).expand(b, t_prime, 1)
    next_z = next_target_quantiles.gather(2, index).squeeze(2)          # (B, T')
    not_done = torch.ones_like(rewards) if terminal is None else (~terminal).to(rewards.dtype)
    target = rewards.unsqueeze(1) + gamma * not_done.unsqueeze(1) * next_z
    assert target.shape == (b, t_prime)
    return target.detach()


def select_taken(quantiles: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Z_tau(s, a) of the taken actions.

    Args:
        quantiles: (B, T, A).
        actions: (B,) int64.
    Returns:
        (B, T).
    """
    b, t, _ = quantiles.shape
    assert actions.shape == (b,), (actions.shape, b)
    return quantiles.gather(2, actions.view(b, 1, 1).expand(b, t, 1)).squeeze(2)
