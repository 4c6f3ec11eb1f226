"""Acting (epsilon-greedy, batched) and learning (IQN update, per-member clipping)."""

import dataclasses

import numpy as np
import torch

from sfda_ros.core.agent import (act, clip_grad_norm_per_member, from_members, Learner,
                                 to_members)
from sfda_ros.core.config import Config
from sfda_ros.core.model import Planes
from sfda_ros.core.replay import ReplayBuffer

GRID = (9, 7)


def tiny_config(**learner):
    config = Config.from_dict({'game': {'map': 'tiny', 'n_objects': 8},
                               'model': {'embed_dim': 16, 'n_heads': 2, 'cond_patch': 3,
                                         'dueling_hidden': 16},
                               'learner': {'batch_size': 8, **learner}})
    return config


def obs(b=3, n=4, seed=0):
    rng = np.random.default_rng(seed)
    view = (rng.random((b, n, 6, 7, 7)) < 0.3).astype(np.uint8)
    positions = np.stack([rng.integers(1, 8, (b, n)), rng.integers(1, 6, (b, n))], -1)
    table = torch.ones(2, *GRID)
    table[1, :4] = 0
    ids = rng.integers(0, 2, (b, n))
    return view, positions, Planes(table, torch.as_tensor(ids)), Planes(table * 3, torch.as_tensor(
        ids))


def test_member_layouts_round_trip():
    x = torch.arange(2 * 4 * 3).view(2, 4, 3)
    assert to_members(x, 4).shape == (4, 2, 3) and to_members(x, 1).shape == (1, 8, 3)
    assert torch.equal(from_members(to_members(x, 4), 2, 4), x)
    assert torch.equal(from_members(to_members(x, 1), 2, 4), x)
    assert torch.equal(to_members(x, 4)[1], x[:, 1])             # member 1 = agent 1


def test_act_epsilon_extremes():
    learner = Learner(tiny_config(), GRID, 6)
    view, positions, dc, adc = obs()
    rng = np.random.default_rng(0)
    greedy = act(learner.online, view, positions, dc, adc, 0.0, 4, rng,
                 torch.Generator().manual_seed(0))
    assert greedy.shape == (3, 4) and greedy.dtype == np.int64
    again = act(learner.online, view, positions, dc, adc, 0.0, 4, rng,
                torch.Generator().manual_seed(0))
    assert np.array_equal(greedy, again)
    randoms = np.stack([act(learner.online, view, positions, dc, adc, 1.0, 4, rng)
                        for _ in range(50)])
    assert set(np.unique(randoms)) == {0, 1, 2, 3}


def test_greedy_act_uses_each_agents_own_network():
    learner = Learner(tiny_config(), GRID, 6)
    view, positions, dc, adc = obs(b=1)
    gen = torch.Generator().manual_seed(0)
    joint = act(learner.online, view, positions, dc, adc, 0.0, 4, np.random.default_rng(0),
                gen)
    for i in range(4):
        net = learner.online.member(i)
        gen_i = torch.Generator().manual_seed(0)
        taus = torch.rand(4, 1, 4, generator=gen_i)[i:i + 1]      # the same tau draws
        q = net(torch.as_tensor(view[:, i:i + 1]).float().transpose(0, 1),
                torch.as_tensor(positions[:, i:i + 1]).transpose(0, 1),
                Planes(dc.table, dc.index[:, i:i + 1].T),
                Planes(adc.table, adc.index[:, i:i + 1].T),
                taus)
        assert int(q.mean(2).argmax(-1)) == joint[0, i]


def test_clip_per_member():
    learner = Learner(tiny_config(), GRID, 6)
    for p in learner.online.parameters():
        p.grad = torch.ones_like(p)
        p.grad[1] *= 0.0001
    norms = clip_grad_norm_per_member(learner.online, 0.1)
    assert norms[0] > 0.1 and norms[1] < 0.1
    after = torch.zeros(4)
    for p in learner.online.parameters():
        after += p.grad.reshape(4, -1).pow(2).sum(1)
    assert torch.allclose(after.sqrt()[0], torch.tensor(0.1), atol=1e-4)
    assert torch.allclose(after.sqrt()[1], norms[1], atol=1e-6)


def replay_with_data(n=4):
    buffer = ReplayBuffer(64, n, 6, 7)
    for seed in range(10):
        view, positions, dc, _ = obs(b=3, n=n, seed=seed)
        rng = np.random.default_rng(seed)
        buffer.add(view, positions, dc.index.numpy(), dc.index.numpy(), rng.integers(0, 4, (3, n)),
                   rng.random((3, n)).astype(np.float32), view, positions)
    return buffer


def test_update_lowers_the_loss_on_a_fixed_batch():
    for shared in (False, True):
        learner = Learner(tiny_config(shared_params=shared, lr=3e-3, grad_clip=10.0), GRID, 6)
        _, _, dc, adc = obs()
        batch = replay_with_data().sample(8, learner.n_members, np.random.default_rng(0))
        first = learner.update(batch, dc.table, adc.table)
        for _ in range(40):
            last = learner.update(batch, dc.table, adc.table)
        assert last < 0.5 * first, (shared, first, last)
        assert learner.updates == 41


def test_independent_learners_do_not_share_gradients():
    config = tiny_config()
    learner = Learner(config, GRID, 6)
    before = {k: v.clone() for k, v in learner.online.state_dict().items()}
    _, _, dc, adc = obs()
    batch = replay_with_data().sample(8, 4, np.random.default_rng(0))
    batch['rewards'][1:] = 0.0
    # member 0 alone: the other members' update must not depend on member 0's rewards
    other = Learner(config, GRID, 6)
    other.online.load_state_dict(before)
    other.target.load_state_dict(learner.target.state_dict())
    batch2 = {k: v.clone() for k, v in batch.items()}
    batch2['rewards'][0] = 100.0
    learner.update(batch, dc.table, adc.table)
    other.update(batch2, dc.table, adc.table)
    a, b = learner.online.state_dict(), other.online.state_dict()
    assert all(torch.equal(a[k][1:], b[k][1:]) for k in a)
    assert any(not torch.equal(a[k][0], b[k][0]) for k in a)


def test_target_sync_copies():
    learner = Learner(dataclasses.replace(tiny_config()), GRID, 6)
    with torch.no_grad():
        next(learner.online.parameters()).add_(1.0)
    assert not torch.equal(next(learner.online.parameters()), next(learner.target.parameters()))
    learner.sync_target()
    assert torch.equal(next(learner.online.parameters()), next(learner.target.parameters()))
