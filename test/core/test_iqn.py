"""IQN math: cosine embedding, quantile Huber loss (hand-computed), double-DQN target."""

import math

import pytest
import torch

from sfda_ros.core.iqn import (cosine_basis_functions, greedy_actions, huber, iqn_target,
                               quantile_huber_loss, select_taken)


def test_cosine_basis_functions_values_and_shape():
    taus = torch.tensor([[0.0, 0.5, 1.0]])
    out = cosine_basis_functions(taus, 2)
    assert out.shape == (1, 3, 2)
    expected = torch.tensor([[[1.0, 1.0], [0.0, -1.0], [-1.0, 1.0]]])
    assert torch.allclose(out, expected, atol=1e-6)


def test_huber_both_branches():
    u = torch.tensor([-3.0, -0.5, 0.0, 0.5, 3.0])
    assert torch.allclose(huber(u, 1.0), torch.tensor([2.5, 0.125, 0.0, 0.125, 2.5]))


def test_quantile_huber_loss_hand_computed():
    # u_0 = 0.5 - 0 = 0.5 >= 0: |0.25 - 0| * 0.125; u_1 = 0.5 - 1 = -0.5 < 0: |0.75 - 1| * 0.125
    quantiles = torch.tensor([[0.0, 1.0]])
    taus = torch.tensor([[0.25, 0.75]])
    targets = torch.tensor([[0.5]])
    assert quantile_huber_loss(quantiles, targets, taus).item() == pytest.approx(0.0625)
    # the linear branch: u = 3, tau = 0.5 -> 0.5 * (3 - 0.5) = 1.25; two targets are averaged
    loss = quantile_huber_loss(torch.tensor([[0.0]]), torch.tensor([[3.0, 0.0]]),
                               torch.tensor([[0.5]]))
    assert loss.item() == pytest.approx((1.25 + 0.0) / 2)
    # per-transition values and the batch mean
    per = quantile_huber_loss(torch.tensor([[0.0], [0.0]]), torch.tensor([[3.0], [-3.0]]),
                              torch.tensor([[0.9], [0.9]]), reduce=False)
    assert per.shape == (2,)
    assert per.tolist() == pytest.approx([0.9 * 2.5, 0.1 * 2.5])


def test_quantile_loss_gradient_pushes_towards_quantile():
    q = torch.zeros(1, 1, requires_grad=True)
    targets = torch.linspace(-1, 1, 101).view(1, -1)
    for tau, sign in ((0.9, -1), (0.1, 1)):
        q.grad = None
        quantile_huber_loss(q, targets, torch.tensor([[tau]])).backward()
        assert math.copysign(1, q.grad.item()) == sign   # descent moves q up for tau 0.9


def test_quantile_loss_shape_checks():
    with pytest.raises(AssertionError):
        quantile_huber_loss(torch.zeros(2, 3), torch.zeros(2, 4), torch.zeros(2, 4))


def test_iqn_target_double_dqn_and_no_terminal():
    next_target = torch.tensor([[[1.0, 5.0], [3.0, 7.0]]])      # (B=1, T'=2, A=2)
    target = iqn_target(torch.tensor([1.0]), next_target, torch.tensor([1]), 0.9)
    assert target.shape == (1, 2)
    assert target.tolist()[0] == pytest.approx([5.5, 7.3])
    # time-limit truncation bootstraps; only a real terminal cuts the bootstrap
    cut = iqn_target(torch.tensor([1.0]), next_target, torch.tensor([1]), 0.9,
                     terminal=torch.tensor([True]))
    assert cut.tolist()[0] == pytest.approx([1.0, 1.0])
    # n-step returns: a discount per transition (gamma^n, n cut at an episode's end)
    two = iqn_target(torch.tensor([1.0, 2.0]), next_target.repeat(2, 1, 1),
                     torch.tensor([1, 0]), torch.tensor([0.81, 0.9]))
    assert two.tolist()[0] == pytest.approx([1 + 0.81 * 5, 1 + 0.81 * 7])
    assert two.tolist()[1] == pytest.approx([2 + 0.9 * 1, 2 + 0.9 * 3])


def test_greedy_and_select_taken():
    quantiles = torch.tensor([[[0.0, 1.0, 0.5], [0.0, 3.0, 0.5]]])   # (B=1, T=2, A=3)
    assert greedy_actions(quantiles).tolist() == [1]
    assert select_taken(quantiles, torch.tensor([2])).tolist() == [[0.5, 0.5]]
