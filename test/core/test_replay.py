"""Replay ring buffer (compact dtypes, wrap-around, member layouts) and plane tables."""

import numpy as np
import pytest
import torch

from sfda_ros.core.replay import PlaneTable, ReplayBuffer


def fill(buffer, m, start=0, n=2):
    k = np.arange(start, start + m)
    view = np.broadcast_to((k % 2).reshape(m, 1, 1, 1, 1), (m, n, 3, 3, 3)).astype(np.uint8)
    positions = np.stack([np.stack([k, k + i], -1) for i in range(n)], 1)
    ids = np.broadcast_to(k.reshape(m, 1) % 5, (m, n))
    actions = np.broadcast_to(k.reshape(m, 1) % 4, (m, n))
    rewards = np.broadcast_to(k.reshape(m, 1).astype(np.float32), (m, n))
    buffer.add(view, positions, ids, ids, actions, rewards, view, positions + 1)


def test_compact_storage_dtypes():
    buffer = ReplayBuffer(10, n_agents=2, n_channels=3, view_size=3)
    assert buffer.local_view.dtype == np.uint8 and buffer.positions.dtype == np.int16
    assert buffer.dc_id.dtype == np.int32 and buffer.actions.dtype == np.uint8


def test_ring_wraps_and_keeps_the_newest():
    buffer = ReplayBuffer(10, n_agents=2, n_channels=3, view_size=3)
    fill(buffer, 6)
    assert len(buffer) == 6 and buffer.pointer == 6
    fill(buffer, 6, start=6)
    assert len(buffer) == 10 and buffer.pointer == 2
    assert sorted(buffer.rewards[:, 0].tolist()) == list(range(2, 12))


def test_sample_layouts_independent_and_shared():
    buffer = ReplayBuffer(50, n_agents=2, n_channels=3, view_size=3)
    fill(buffer, 50)
    rng = np.random.default_rng(0)
    batch = buffer.sample(8, 2, rng)
    assert batch['local_view'].shape == (2, 8, 3, 3, 3)
    assert batch['local_view'].dtype == torch.float32
    assert batch['positions'].shape == (2, 8, 2) and batch['actions'].dtype == torch.int64
    # member g only sees agent g: agent i's y coordinate is x + i
    ys = batch['positions'][..., 1] - batch['positions'][..., 0]
    assert (ys[0] == 0).all() and (ys[1] == 1).all()
    assert torch.equal(batch['next_positions'], batch['positions'] + 1)
    assert torch.equal(batch['rewards'], batch['positions'][..., 0].float())
    shared = buffer.sample(64, 1, rng)
    agents = (shared['positions'][..., 1] - shared['positions'][..., 0]).unique().tolist()
    assert shared['actions'].shape == (1, 64) and agents == [0, 1]
    with pytest.raises(ValueError):
        buffer.sample(4, 3, rng)


def test_state_round_trip():
    buffer = ReplayBuffer(20, n_agents=2, n_channels=3, view_size=3)
    fill(buffer, 13)
    other = ReplayBuffer(20, n_agents=2, n_channels=3, view_size=3)
    other.load_state_dict(buffer.state_dict())
    a = buffer.sample(16, 2, np.random.default_rng(1))
    b = other.sample(16, 2, np.random.default_rng(1))
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_plane_table_ids_are_stable():
    table = PlaneTable((3, 2))
    planes = np.zeros((2, 2, 3, 2))
    planes[0, 1, 0, 0] = 1
    planes[1, 0] = 2
    ids = table.ids(planes)
    assert ids.shape == (2, 2) and ids.dtype == np.int32
    assert ids.tolist() == [[0, 1], [2, 0]]
    assert len(table) == 3 and table.tensor().shape == (3, 3, 2)
    assert torch.equal(table.tensor()[ids[1, 0]], torch.full((3, 2), 2.0))
    copy = PlaneTable((3, 2))
    copy.load_state_dict(table.state_dict())
    assert copy.ids(planes).tolist() == ids.tolist() and len(copy) == 3


def test_plane_table_compact_keeps_referenced_planes_and_remaps_the_replay():
    table = PlaneTable((3, 2))
    planes = np.zeros((6, 3, 2), np.float32)
    for k in range(6):
        planes[k].flat[k] = k + 1
    assert table.ids(planes).tolist() == list(range(6))
    buffer = ReplayBuffer(10, n_agents=2, n_channels=3, view_size=3)
    fill(buffer, 4)                              # ids k % 5 for k = 0..3 -> 0, 1, 2, 3
    buffer.adc_id[:4] = [[5, 5], [3, 3], [5, 3], [3, 5]]
    before_dc = [table.tensor()[i].clone() for i in buffer.dc_id[:4, 0]]
    remap = table.compact(np.concatenate([buffer.dc_id[:4].ravel(), buffer.adc_id[:4].ravel()]))
    assert len(table) == 5 and remap.tolist() == [0, 1, 2, 3, -1, 4]
    buffer.remap_planes(remap, remap)
    assert buffer.adc_id[:4].tolist() == [[4, 4], [3, 3], [4, 3], [3, 4]]
    for i, plane in zip(buffer.dc_id[:4, 0], before_dc):
        assert torch.equal(table.tensor()[i], plane)
    assert table.ids(planes[5:6]).tolist() == [4]          # still found by content
    assert table.ids(planes[4:5]).tolist() == [5]          # a dropped plane comes back new


def test_plane_table_tensor_is_cached_per_device_until_a_plane_is_added():
    table = PlaneTable((3, 2))
    table.ids(np.ones((3, 2)))
    first = table.tensor(torch.device('cpu'))
    assert table.tensor(torch.device('cpu')) is first and table.tensor('cpu') is first
    table.ids(np.zeros((3, 2)))
    assert len(table.tensor('cpu')) == 2
