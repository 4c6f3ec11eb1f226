"""sfDA6-X / sfDA7-X: shapes of every stage, padding, Planes == dense, sfDA7 = sfDA6 + ADC."""

import dataclasses

import numpy as np
import pytest
import torch

from sfda_ros.core.config import Config, ModelConfig
from sfda_ros.core.model import (build_model, ConditionalCache, pad_and_patch, Planes, SfdaNet,
                                 stream_names, stream_width)

GRID = (49, 25)


def inputs(g=2, b=3, c=6, r=7, seed=0):
    gen = torch.Generator().manual_seed(seed)
    local_view = (torch.rand(g, b, c, r, r, generator=gen) < 0.3).float()
    positions = torch.stack([torch.randint(1, 48, (g, b), generator=gen),
                             torch.randint(1, 24, (g, b), generator=gen)], dim=-1)
    dc = (torch.rand(g, b, *GRID, generator=gen) < 0.5).float()
    adc = torch.randint(0, 4, (g, b, *GRID), generator=gen).float()
    taus = torch.rand(g, b, 4, generator=gen)
    return local_view, positions, dc, adc, taus


def make(kind='sfda7', members=2, **model):
    torch.manual_seed(0)
    config = ModelConfig(kind=kind, **model)
    return SfdaNet(config, 6, 7, GRID, n_members=members, adc_scale=3.0)


def test_stream_widths_rule():
    assert stream_width(ModelConfig(kind='sfda6')) == 32
    assert stream_width(ModelConfig(kind='sfda7')) == 20           # 64 / 3 -> 20 (4 heads)
    assert stream_width(ModelConfig(kind='sfda7', cond_dim=24)) == 24
    assert stream_names('sfda7') == ('position', 'dc', 'adc')


def test_pad_and_patch_keeps_every_cell():
    planes = torch.arange(49 * 25, dtype=torch.float32).view(1, 49, 25)
    patches = pad_and_patch(planes, 5)
    assert patches.shape == (1, 10 * 5, 25)
    # every cell appears exactly once; the padding is zero
    values = patches[patches > 0]
    assert sorted(values.tolist()) == list(range(1, 49 * 25))
    assert patches[0, 0].tolist()[:5] == [0, 1, 2, 3, 4]           # patch (0, 0): x 0, y 0..4


def test_shapes_of_every_stage():
    net = make()
    local_view, positions, dc, adc, taus = inputs()
    v_sal, sal = net.conditional(positions, dc, adc, want_saliency=True)
    assert v_sal.shape == (2, 3, 60)
    assert sal['position'].shape == (2, 3, 4, 51) and sal['adc'].shape == (2, 3, 4, 51)
    h, sal = net.embed_state(local_view, positions, dc, adc, want_saliency=True)
    assert h.shape == (2, 3, 64)
    assert sal['local'].shape == (2, 3, 4, 50)
    assert torch.allclose(sal['local'].sum(-1), torch.ones(2, 3, 4), atol=1e-5)
    quantiles = net.head(h, taus)
    assert quantiles.shape == (2, 3, 4, 4)
    q2, saliency = net(local_view, positions, dc, adc, taus, want_saliency=True)
    assert torch.allclose(q2, net(local_view, positions, dc, adc, taus), atol=1e-5)
    assert set(saliency) == {'position', 'dc', 'adc', 'local'}


def test_last_column_and_row_are_not_dropped():
    net = make()
    local_view, positions, dc, adc, taus = inputs()
    base = net(local_view, positions, dc, adc, taus)
    dc2 = dc.clone()
    dc2[..., 48, 24] = 1 - dc2[..., 48, 24]     # the cells stride-5 patching used to drop
    assert not torch.allclose(base, net(local_view, positions, dc2, adc, taus))


def test_positional_fast_path_equals_one_hot_plane():
    net = make()
    _, positions, _, _, _ = inputs()
    stream = net.streams['position']
    plane = torch.zeros(2, 3, *GRID)
    g, b = torch.meshgrid(torch.arange(2), torch.arange(3), indexing='ij')
    plane[g, b, positions[..., 0], positions[..., 1]] = 1.0
    fast, _ = stream.forward_positions(positions)
    dense, _ = stream(plane)
    assert torch.allclose(fast, dense, atol=1e-5)


def plane_tables():
    """DC / ADC plane tables (5 and 7 distinct planes) and each sample's row, (G=2, B=3)."""
    table = (torch.rand(5, *GRID) < 0.5).float()
    adc_table = torch.randint(0, 4, (7, *GRID)).float()
    index = torch.tensor([[0, 4, 4], [2, 0, 1]])
    adc_index = torch.tensor([[6, 6, 0], [3, 1, 6]])
    return table, adc_table, index, adc_index


def test_planes_table_equals_dense():
    net = make()
    local_view, positions, _, _, taus = inputs()
    table, adc_table, index, adc_index = plane_tables()
    dense = net(local_view, positions, table[index], adc_table[adc_index], taus)
    compact = net(local_view, positions, Planes(table, index), Planes(adc_table, adc_index),
                  taus)
    assert torch.allclose(dense, compact, atol=1e-5)


def test_sfda7_is_sfda6_plus_adc_stream():
    sfda6 = make('sfda6', cond_dim=20).state_dict()
    sfda7 = make('sfda7', cond_dim=20).state_dict()
    assert set(sfda6) < set(sfda7)
    extra = set(sfda7) - set(sfda6)
    assert extra and all(k.startswith('streams.adc.') for k in extra)
    differing = {k for k in sfda6 if sfda6[k].shape != sfda7[k].shape}
    assert differing == {'phi.weight'}                 # phi reads one more saliency vector
    assert sfda6['phi.weight'].shape == (2, 40, 64) and sfda7['phi.weight'].shape == (2, 60, 64)
    # default widths (64 / #streams): still a superset, only the ADC stream is new
    assert set(make('sfda6').state_dict()) < set(make('sfda7').state_dict())


def test_sfda6_ignores_adc_and_sfda7_needs_it():
    net6 = make('sfda6')
    local_view, positions, dc, adc, taus = inputs()
    assert torch.equal(net6(local_view, positions, dc, adc, taus),
                       net6(local_view, positions, dc, None, taus))
    net7 = make('sfda7')
    with pytest.raises(ValueError):
        net7(local_view, positions, dc, None, taus)
    assert not torch.allclose(net7(local_view, positions, dc, adc, taus),
                              net7(local_view, positions, dc, adc * 0, taus))


def test_members_are_independent_and_extractable():
    net = make(members=2)
    local_view, positions, dc, adc, taus = inputs()
    out = net(local_view, positions, dc, adc, taus)
    out[0].sum().backward()                               # a loss of member 0 only
    for name, p in net.named_parameters():
        assert p.grad[1].abs().max() == 0, name
    single = net.member(1)
    assert single.n_members == 1
    alone = single(local_view[1:], positions[1:], dc[1:], adc[1:], taus[1:])
    assert torch.allclose(alone, out[1:], atol=1e-5)


def test_build_model_members_follow_shared_params():
    config = Config()
    assert build_model(config, GRID, 6).n_members == 4
    shared = dataclasses.replace(config, learner=dataclasses.replace(config.learner,
                                                                     shared_params=True))
    assert build_model(shared, GRID, 6).n_members == 1
    n_params = sum(p.numel() for p in build_model(shared, GRID, 6).parameters())
    assert 50_000 < n_params < 200_000


def test_bfloat16_matmul_is_close():
    net = make()
    local_view, positions, dc, adc, taus = inputs()
    exact = net(local_view, positions, dc, adc, taus)
    approx = net.set_matmul_precision('bfloat16')(local_view, positions, dc, adc, taus)
    assert approx.dtype == torch.float32
    assert torch.allclose(exact, approx, atol=0.05)
    with pytest.raises(ValueError):
        net.set_matmul_precision('int8')


def test_encoded_planes_equal_planes():
    from sfda_ros.core.model import EncodedPlanes
    net = make()
    local_view, positions, _, _, taus = inputs()
    table, adc_table, index, adc_index = plane_tables()
    with torch.no_grad():
        planes = net(local_view, positions, Planes(table, index), Planes(adc_table, adc_index),
                     taus)
        encoded = net(local_view, positions,
                      EncodedPlanes(net.encode_planes('dc', table), index),
                      EncodedPlanes(net.encode_planes('adc', adc_table), adc_index), taus)
    assert torch.allclose(planes, encoded, atol=1e-5)


@pytest.mark.parametrize('kind', ['sfda6', 'sfda7'])
def test_conditional_cache_equals_forward(kind):
    net = make(kind).eval()
    local_view, positions, dc, adc, taus = inputs()
    dc[1, 2] = dc[0, 0]                          # a plane two members share, cached per member
    cache = ConditionalCache(net)
    assert cache.position_table.shape == (2, 49 * 25, stream_width(net.config))
    with torch.inference_mode():
        want = net(local_view, positions, dc, adc, taus)
    for _ in range(2):                           # first: encode the planes; then: cache hits
        got = cache(local_view.numpy(), positions.numpy(), dc.numpy(),
                    adc.numpy() if kind == 'sfda7' else None, taus)
        assert torch.allclose(got, want, atol=1e-5), (got - want).abs().max()
    assert len(cache.plane_vectors) == 6 * (2 if kind == 'sfda7' else 1)
    # a new DC on one sample changes only that sample's quantiles
    dc2 = dc.clone()
    dc2[0, 1] = 1 - dc2[0, 1]
    got = cache(local_view, positions.numpy(), dc2.numpy(), adc.numpy(), taus)
    changed = (got - want).abs().amax(dim=(2, 3)) > 1e-6
    assert changed.tolist() == [[False, True, False], [False, False, False]]
    if kind == 'sfda7':
        with pytest.raises(ValueError, match='ADC'):
            cache(local_view, positions.numpy(), dc.numpy(), None, taus)


def test_adapt_weights_to_one_shared_n_independent_network():
    from sfda_ros.core.model import adapt_weights
    from sfda_ros.core.observation import local_views
    torch.manual_seed(1)
    source = SfdaNet(ModelConfig(kind='sfda7'), 6, 7, GRID, n_members=4, adc_scale=3.0)
    with torch.no_grad():
        # Learner 2 sees every other agent alike: the adapted net must then act exactly as it.
        w = source.local_embed.weight                                   # (G, C, d), patch 1
        w[2, 2] = w[2, 1]
        w[2, 3] = w[2, 1]
    target = SfdaNet(ModelConfig(kind='sfda7'), 4, 7, GRID, n_members=1, adc_scale=3.0)
    target.load_state_dict(adapt_weights(source.state_dict(), 'per_agent', 4, target,
                                         'self_others', member=2))
    rng = np.random.default_rng(0)
    walls = np.zeros(GRID, dtype=bool)
    walls[0], walls[-1], walls[:, 0], walls[:, -1] = True, True, True, True
    objects = rng.random((1, *GRID)) < 0.1
    positions = np.array([[[10, 10], [11, 10], [10, 12], [13, 9]]])   # distinct cells
    per_agent = torch.as_tensor(local_views(walls, objects, positions, 7, 'per_agent'))
    self_others = torch.as_tensor(local_views(walls, objects, positions, 7, 'self_others'))
    pos = torch.as_tensor(positions[:, 2:3])                            # (1, 1, 2) agent 2
    dc = (torch.rand(1, 1, *GRID) < 0.5).float()
    adc = torch.randint(0, 4, (1, 1, *GRID)).float()
    taus = torch.rand(1, 1, 8)
    with torch.no_grad():
        member = SfdaNet(ModelConfig(kind='sfda7'), 6, 7, GRID, n_members=1, adc_scale=3.0)
        member.load_state_dict({k: v[2:3] for k, v in source.state_dict().items()})
        expected = member(per_agent[:, 2:3].float(), pos, dc, adc, taus)
        got = target(self_others[:, 2:3].float(), pos, dc, adc, taus)
    assert torch.allclose(expected, got, atol=1e-5)
    with pytest.raises(ValueError, match='cannot adapt'):
        adapt_weights(target.state_dict(), 'self_others', 4, member, 'per_agent')
    with pytest.raises(ValueError, match='cannot take'):
        adapt_weights(target.state_dict(), 'self_others', 4, source, 'self_others')
    wrong = SfdaNet(ModelConfig(kind='sfda7', embed_dim=32), 4, 7, GRID, n_members=1,
                    adc_scale=3.0)
    with pytest.raises(ValueError, match='does not fit'):
        adapt_weights(source.state_dict(), 'per_agent', 4, wrong, 'self_others')


def test_a_memory_stream_is_one_more_conditional_stream():
    net = make('sfda7', memory='seen').eval()
    assert net.streams_order == ('position', 'dc', 'adc', 'memory')
    assert stream_width(net.config) == 16                       # 64 / 4 streams
    local_view, positions, dc, adc, taus = inputs()
    memory = torch.rand(2, 3, *GRID)
    with torch.inference_mode():
        want = net(local_view, positions, dc, adc, taus, memory=memory)
        other = net(local_view, positions, dc, adc, taus, memory=torch.zeros_like(memory))
        with pytest.raises(ValueError, match='memory'):
            net(local_view, positions, dc, adc, taus)
    assert not torch.allclose(want, other)
    got = ConditionalCache(net)(local_view, positions.numpy(), dc.numpy(), adc.numpy(), taus,
                                memory.numpy())
    assert torch.allclose(got, want, atol=1e-5)
    with pytest.raises(ValueError, match='memory'):
        ConditionalCache(net)(local_view, positions.numpy(), dc.numpy(), adc.numpy(), taus)


def test_local_planes_append_the_windows_of_the_conditional_planes():
    """model.local_planes: channel C + k holds the window of plane k around the agent (0 off
    the map, the ADC divided by adc_scale); Planes, dense and the node's cache agree."""
    net = make('sfda7', memory='seen', local_planes=True).eval()
    local_view, positions, dc, adc, taus = inputs()
    positions[0, 0] = torch.tensor([0, 24])                     # a corner: the window spills
    memory = torch.rand(2, 3, *GRID)
    view = net.with_local_planes(local_view, positions, dc, adc, memory)
    assert view.shape == (2, 3, 6 + 3, 7, 7)
    assert torch.equal(view[:, :, :6], local_view)
    for g, b in ((0, 0), (1, 2)):
        x, y = positions[g, b].tolist()
        for i in range(7):
            for j in range(7):
                cx, cy = x + i - 3, y + j - 3
                inside = 0 <= cx < GRID[0] and 0 <= cy < GRID[1]
                want = [dc[g, b, cx, cy], adc[g, b, cx, cy] / 3.0, memory[g, b, cx, cy]] \
                    if inside else [0.0, 0.0, 0.0]
                assert torch.allclose(view[g, b, 6:, i, j], torch.tensor(want))
    with torch.inference_mode():
        dense = net(local_view, positions, dc, adc, taus, memory=memory)
        table = Planes(dc.reshape(6, *GRID), torch.arange(6).view(2, 3))
        adc_table = Planes(adc.reshape(6, *GRID), torch.arange(6).view(2, 3))
        planes = net(local_view, positions, table, adc_table, taus, memory=memory)
    cached = ConditionalCache(net)(local_view, positions.numpy(), dc.numpy(), adc.numpy(),
                                   taus, memory.numpy())
    assert torch.allclose(dense, planes, atol=1e-5) and torch.allclose(dense, cached, atol=1e-5)
    assert net.local_embed.weight.shape[1] == 9                 # (6 + 3) channels x 1 x 1


def test_saliency_grid_gives_each_patch_weight_to_the_cells_it_covers():
    """A 5 x 3 map in patches of 2: 3 x 2 patches, the last row and column cut off; the
    heads' mean, the token's own column dropped, the most attended patch 1."""
    import torch
    from sfda_ros.core.model import saliency_grid
    weights = torch.tensor([[0.0, 1, 2, 3, 4, 5, 6], [0.0, 3, 2, 1, 4, 5, 6]])  # (heads, 1 + 6)
    grid = saliency_grid(weights, (5, 3), 2)
    assert grid.shape == (5, 3) and grid.dtype == np.float32
    patches = np.array([[2, 2], [2, 4], [5, 6]]) / 6                       # (3, 2) means / max
    want = np.repeat(np.repeat(patches, 2, 0), 2, 1)[:5, :3]
    assert np.allclose(grid, want)


def test_a_brain_gives_a_saliency_map_per_conditional_stream():
    from sfda_ros.core.brains import untrained_brain
    from sfda_ros.core.dc import aggregate_adc, named_dc
    from sfda_ros.core.world import load_world
    world = load_world('central_room')
    brain = untrained_brain('sfda7', 4, world.shape, 1, 0, 'cpu')
    assert brain.saliency_maps() == {}                                   # nothing decided yet
    dcs = np.stack([named_dc(n, world.shape) for n in ('entire', 'half0', 'half1', 'half2')])
    objects = np.zeros(world.shape, bool)
    positions = np.asarray(world.start_cells[:4])
    brain.act(1, world.walls, objects, positions, dcs[1], aggregate_adc(dcs)[1])
    maps = brain.saliency_maps()
    assert {'position', 'dc', 'adc'} <= set(maps)
    for grid in maps.values():
        assert grid.shape == world.shape and grid.min() >= 0 and np.isclose(grid.max(), 1)


# ------------------------------------------------------------- map-independent networks

def map_inputs(shape, g=1, b=3, seed=0):
    """Inputs on a (X, Y) map of any shape: view, positions, dc, adc, memory, walls, taus."""
    gen = torch.Generator().manual_seed(seed)
    local_view = (torch.rand(g, b, 6, 7, 7, generator=gen) < 0.3).float()
    positions = torch.stack([torch.randint(0, shape[0], (g, b), generator=gen),
                             torch.randint(0, shape[1], (g, b), generator=gen)], dim=-1)
    dc = (torch.rand(g, b, *shape, generator=gen) < 0.5).float()
    adc = torch.randint(0, 4, (g, b, *shape), generator=gen).float()
    memory = torch.rand(g, b, *shape, generator=gen)
    walls = (torch.rand(g, b, *shape, generator=gen) < 0.2).float()
    walls[:, :] = walls[0, 0]                                     # one map for every sample
    return local_view, positions, dc, adc, memory, walls, torch.rand(g, b, 4, generator=gen)


def anymap_net(members=1, memory='seen'):
    torch.manual_seed(0)
    config = ModelConfig(kind='sfda7', memory=memory, local_planes=True, working_grid=(20, 10),
                         map_stream=True, cond_dim=16)
    return SfdaNet(config, 6, 7, (20, 10), n_members=members, adc_scale=3.0).eval()


def test_working_cells_hold_each_cell_centre():
    from sfda_ros.core.model import working_cells
    cells = torch.tensor([[0, 0], [99, 59], [50, 30], [1, 1]])
    got = working_cells(cells, (100, 60), (50, 25)).tolist()
    assert got == [[0, 0], [49, 24], [25, 12], [0, 0]]
    small = working_cells(torch.tensor([[0, 0], [19, 11]]), (20, 12), (50, 25)).tolist()
    assert small == [[1, 1], [48, 23]]                    # upsampled: the centre's cell
    same = torch.tensor([[3, 4]])
    assert working_cells(same, (50, 25), (50, 25)) is same


def test_a_map_independent_network_plays_maps_of_any_shape():
    net = anymap_net()
    assert net.streams_order == ('position', 'dc', 'adc', 'memory', 'map')
    assert net.map_independent and net.grid_shape == (20, 10)
    for shape in ((24, 12), (20, 10), (61, 37), (9, 30)):
        view, pos, dc, adc, memory, walls, taus = map_inputs(shape)
        with torch.inference_mode():
            q = net(view, pos, dc, adc, taus, memory=memory, walls=walls)
            other_map = net(view, pos, dc, adc, taus, memory=memory, walls=1 - walls)
        assert q.shape == (1, 3, 4, 4) and torch.isfinite(q).all()
        assert not torch.allclose(q, other_map)                  # the map stream is read
        with pytest.raises(ValueError, match='wall'):
            net(view, pos, dc, adc, taus, memory=memory)


def test_a_fixed_map_network_refuses_another_map():
    net = make('sfda7', members=1).eval()
    view, pos, dc, adc, _, _, taus = map_inputs((24, 12))
    with pytest.raises(ValueError, match=r'built for a \(49, 25\) map, not \(24, 12\)'):
        net(view, pos, dc, adc, taus)
    with pytest.raises(ValueError, match='built for a'):
        ConditionalCache(net)(view, pos.numpy(), dc.numpy(), adc.numpy(), taus)


def test_conditional_cache_equals_forward_on_any_map():
    net = anymap_net(members=2)
    cache = ConditionalCache(net)
    for shape in ((24, 12), (61, 37)):                          # one cache, two maps
        view, pos, dc, adc, memory, walls, taus = map_inputs(shape, g=2)
        with torch.inference_mode():
            want = net(view, pos, dc, adc, taus, memory=memory, walls=walls)
        got = cache(view.numpy(), pos.numpy(), dc.numpy(), adc.numpy(), taus, memory.numpy(),
                    walls.numpy())
        assert torch.allclose(got, want, atol=1e-5), (got - want).abs().max()


def test_a_map_independent_start_first_plays_as_its_source():
    from sfda_ros.core.model import map_independent_start
    torch.manual_seed(0)
    source = SfdaNet(ModelConfig(kind='sfda7', memory='seen', local_planes=True), 6, 7,
                     (20, 10), n_members=1, adc_scale=3.0).eval()
    target = anymap_net()
    target.load_state_dict(map_independent_start(source.state_dict(), target))
    view, pos, dc, adc, memory, walls, taus = map_inputs((20, 10))
    with torch.inference_mode():
        want = source(view, pos, dc, adc, taus, memory=memory)
        got = target(view, pos, dc, adc, taus, memory=memory, walls=walls)
    assert torch.allclose(got, want, atol=1e-5)          # the map stream starts ignored
    wider = SfdaNet(ModelConfig(kind='sfda7', memory='seen', local_planes=True), 6, 7, (30, 10),
                    n_members=1, adc_scale=3.0)
    with pytest.raises(ValueError, match='does not fit'):
        map_independent_start(wider.state_dict(), target)     # another token count


def test_a_team_stream_started_from_a_seen_network_first_plays_as_it_and_is_read():
    from sfda_ros.core.model import start_with_new_streams
    source, target = anymap_net(members=2), anymap_net(members=2, memory='both')
    assert target.streams_order == ('position', 'dc', 'adc', 'memory', 'map', 'team')
    assert target.local_plane_names == source.local_plane_names     # own memory windowed
    target.load_state_dict(start_with_new_streams(source.state_dict(), target, ('team',)))
    view, pos, dc, adc, own, walls, taus = map_inputs((24, 12), g=2)
    team = torch.rand(own.shape, generator=torch.Generator().manual_seed(3))
    pair = torch.stack([own, team], dim=2)                       # (G, B, 2, X, Y)
    with torch.inference_mode():
        want = source(view, pos, dc, adc, taus, memory=own, walls=walls)
        got = target(view, pos, dc, adc, taus, memory=pair, walls=walls)
        with pytest.raises(ValueError, match=r"'both' needs \(G, B, 2, X, Y\)"):
            target(view, pos, dc, adc, taus, memory=own, walls=walls)
    assert torch.allclose(got, want, atol=1e-5)          # the team stream starts ignored
    cached = ConditionalCache(target)(view.numpy(), pos.numpy(), dc.numpy(), adc.numpy(), taus,
                                      pair.numpy(), walls.numpy())
    assert torch.allclose(cached, got, atol=1e-5)
    with torch.no_grad():                                # once phi reads it, it counts
        target.phi.weight[:, -16:] = torch.randn(2, 16, 64, generator=torch.Generator()
                                                 .manual_seed(4))
        moved = target(view, pos, dc, adc, taus, memory=pair, walls=walls)
        other = target(view, pos, dc, adc, taus, memory=torch.stack([own, 1 - team], 2),
                       walls=walls)
    assert not torch.allclose(moved, other)
    cached = ConditionalCache(target)(view.numpy(), pos.numpy(), dc.numpy(), adc.numpy(), taus,
                                      pair.numpy(), walls.numpy())
    assert torch.allclose(cached, moved, atol=1e-5)


def context_reference(position, walls, dc, adc, memory, k, r=7):
    """model.context_scales for one agent and one scale, cell by cell: (3, R, R) numpy."""
    x_size, y_size = walls.shape
    floor = 1.0 - walls
    todo = (1.0 - memory) * floor
    open_area = adc <= adc[floor > 0].min()
    planes = (floor, todo * (dc > 0), todo * open_area)
    half = (k * r) // 2
    out = np.zeros((3, r, r))
    for i, j in np.ndindex(r, r):
        for u in range(k):
            for v in range(k):
                x = position[0] - half + i * k + u
                y = position[1] - half + j * k + v
                if 0 <= x < x_size and 0 <= y < y_size:
                    out[:, i, j] += [plane[x, y] for plane in planes]
    return out / (k * k)


def context_net(memory='seen', scales=(3, 5), members=1, frontier_paths=False,
                path_gradients=False, object_paths=False):
    torch.manual_seed(0)
    config = ModelConfig(kind='sfda7', memory=memory, local_planes=True, working_grid=(20, 10),
                         map_stream=True, cond_dim=16, context_scales=scales,
                         frontier_paths=frontier_paths, path_gradients=path_gradients,
                         object_paths=object_paths)
    return SfdaNet(config, 6, 7, (20, 10), n_members=members, adc_scale=3.0).eval()


@pytest.mark.parametrize('memory', ['seen', 'both'])
def test_context_windows_pool_the_floor_left_to_explore_around_the_agent(memory):
    net = context_net(memory)
    assert net.n_view_channels == 6 + 3 + 3 * 2
    view, pos, dc, adc, own, walls, taus = map_inputs((24, 12), b=4)
    pos[0, 0] = torch.tensor([0, 11])                      # a corner: most blocks off the map
    team = torch.rand(own.shape, generator=torch.Generator().manual_seed(5))
    memory_planes = torch.stack([own, team], 2) if memory == 'both' else own
    windows = net.context_windows(pos, dc, adc, memory_planes, walls)
    assert windows.shape == (1, 4, 6, 7, 7)
    read = team if memory == 'both' else own               # 'both': the team's memory
    for b in range(4):
        for s, k in enumerate((3, 5)):
            want = context_reference(pos[0, b].numpy(), walls[0, b].numpy(), dc[0, b].numpy(),
                                     adc[0, b].numpy(), read[0, b].numpy(), k)
            np.testing.assert_allclose(windows[0, b, 3 * s:3 * s + 3].numpy(), want,
                                       atol=1e-5)
    # Planes give what dense planes give; the channels come last in the local input
    table_dc, table_adc = dc[0], adc[0]
    index = torch.arange(4).unsqueeze(0)
    got = net.with_local_planes(view, pos, Planes(table_dc, index), Planes(table_adc, index),
                                memory_planes, Planes(walls[0], index))
    assert got.shape == (1, 4, net.n_view_channels, 7, 7)
    assert torch.allclose(got[:, :, -6:], windows, atol=1e-6)
    assert torch.equal(got[:, :, :6], view)


def test_context_channels_started_at_zero_play_as_the_source_and_are_read():
    from sfda_ros.core.model import start_with_new_streams
    source, target = anymap_net(memory='seen'), context_net('both')
    target.load_state_dict(start_with_new_streams(source.state_dict(), target, ('team',), 6))
    view, pos, dc, adc, own, walls, taus = map_inputs((24, 12), b=5)
    pair = torch.stack([own, torch.rand(own.shape)], 2)
    with torch.inference_mode():
        want = source(view, pos, dc, adc, taus, memory=own, walls=walls)
        got = target(view, pos, dc, adc, taus, memory=pair, walls=walls)
        with pytest.raises(ValueError, match='needs the wall, memory and ADC planes'):
            target.with_local_planes(view, pos, dc, adc, pair)
    assert torch.allclose(got, want, atol=1e-5)                 # the new rows start at zero
    with torch.no_grad():
        target.local_embed.weight[:, -6:] = torch.randn(1, 6, 64)
        moved = target(view, pos, dc, adc, taus, memory=pair, walls=walls)
        explored = target(view, pos, dc, adc, taus, memory=torch.ones_like(pair), walls=walls)
    assert not torch.allclose(moved, explored)                  # the memory's context counts
    cached = ConditionalCache(target)(view.numpy(), pos.numpy(), dc.numpy(), adc.numpy(), taus,
                                      pair.numpy(), walls.numpy())
    assert torch.allclose(cached, moved, atol=1e-5)
    with pytest.raises(ValueError, match='does not fit'):
        start_with_new_streams(source.state_dict(), target, ('team',), 3)


def window_of(plane, position, width, fill):
    """The width x width cells of a numpy (X, Y) plane centred on position, `fill` off it."""
    out = np.full((width, width), fill, dtype=np.float64)
    half = width // 2
    for i, j in np.ndindex(width, width):
        x, y = position[0] - half + i, position[1] - half + j
        if 0 <= x < plane.shape[0] and 0 <= y < plane.shape[1]:
            out[i, j] = plane[x, y]
    return out


def closeness_reference(floor, targets, margin):
    """frontier_closeness by core.baselines.distance_to_targets (another BFS): numpy."""
    from sfda_ros.core.baselines import distance_to_targets
    dist = distance_to_targets(floor[None], targets[None])[0].astype(np.float64)
    mid = dist[margin:-margin, margin:-margin]
    return np.where(mid <= margin, 1.0 - mid / (margin + 1), 0.0)


def test_frontier_closeness_reads_the_path_length_to_the_nearest_target():
    from sfda_ros.core.model import frontier_closeness
    rng = np.random.default_rng(3)
    floor = rng.random((6, 21, 21)) > 0.3
    targets = rng.random((6, 2, 21, 21)) > 0.995
    targets[0] = False                                    # nothing to reach: 0 everywhere
    targets[1, 0] = False
    targets[1, 0, 10, 10] = floor[1, 10, 10] = True       # one target in the middle
    floor[2] = True
    floor[2, :, 12] = False                               # a wall with one door ...
    floor[2, 9, 12] = True
    targets[2] = False
    targets[2, :, 10, 14] = True                          # ... between the middle and it
    got = frontier_closeness(torch.from_numpy(floor), torch.from_numpy(targets), 7).numpy()
    assert got.shape == (6, 2, 7, 7)
    assert (got[0] == 0).all()
    for m in range(6):
        for t in range(2):
            np.testing.assert_allclose(got[m, t], closeness_reference(
                floor[m], targets[m, t], 7), atol=1e-6)
    assert got[1, 0, 3, 3] == 1.0                         # a target reads 1
    assert got[2, 0, 3, 3] == 1.0 - 6 / 8                 # round by the door, not 4 steps
    assert got[2, 0, 3, 5] == 0.0                         # the wall itself


def zero_started_then_moved(net, grown, view, pos, dc, adc, taus, memory, walls):
    """Start `grown` (net with two more local channels) from net's weights, the new rows at
    zero: it plays as net does. Then give those rows random weights: (net's quantiles,
    grown's quantiles now)."""
    from sfda_ros.core.model import start_with_new_streams
    grown.load_state_dict(start_with_new_streams(net.state_dict(), grown, (), 2))
    with torch.inference_mode():
        want = net(view, pos, dc, adc, taus, memory=memory, walls=walls)
        assert torch.allclose(grown(view, pos, dc, adc, taus, memory=memory, walls=walls),
                              want, atol=1e-5)
        grown.local_embed.weight[:, -2:] = torch.randn(1, 2, 64)
        return want, grown(view, pos, dc, adc, taus, memory=memory, walls=walls)


def test_frontier_paths_lead_through_the_floor_to_the_cells_left_to_explore():
    net = context_net('both', scales=(3,))
    paths = context_net('both', scales=(3,), frontier_paths=True)
    assert paths.n_view_channels == net.n_view_channels + 2
    view, pos, dc, adc, own, walls, taus = map_inputs((24, 12), b=4)
    pos[0, 0] = torch.tensor([0, 11])                     # a corner: most cells off the map
    team = torch.rand(own.shape, generator=torch.Generator().manual_seed(6))
    pair = torch.stack([own, team], 2)
    windows = paths.context_windows(pos, dc, adc, pair, walls)
    assert windows.shape == (1, 4, 3 + 2, 7, 7)
    assert torch.equal(windows[:, :, :3], net.context_windows(pos, dc, adc, pair, walls))
    for b in range(4):
        at = pos[0, b].numpy()
        floor = window_of(1.0 - walls[0, b].numpy(), at, 21, 0.0) > 0.5
        stale = floor & (window_of(team[0, b].numpy(), at, 21, 1.0) < 0.5)  # the team's
        lowest = adc[0, b][walls[0, b] < 0.5].min().item()
        areas = (window_of(dc[0, b].numpy(), at, 21, 0.0) > 0,
                 window_of(adc[0, b].numpy(), at, 21, np.inf) <= lowest)
        for t, area in enumerate(areas):
            np.testing.assert_allclose(windows[0, b, 3 + t].numpy(),
                                       closeness_reference(floor, stale & area, 7), atol=1e-6)
    # started from the network without them, they are ignored until their weights move
    _, moved = zero_started_then_moved(net, paths, view, pos, dc, adc, taus, pair, walls)
    with torch.inference_mode():
        seen = torch.stack([own, torch.ones_like(team)], 2)     # the team saw it all
        nothing_left = paths(view, pos, dc, adc, taus, memory=seen, walls=walls)
        rows = paths.local_embed.weight[:, -2:].clone()
        paths.local_embed.weight[:, -2:] = 0                    # the pooled context alone
        pooled = paths(view, pos, dc, adc, taus, memory=seen, walls=walls)
        paths.local_embed.weight[:, -2:] = rows
    assert not torch.allclose(moved, nothing_left)
    assert torch.allclose(nothing_left, pooled, atol=1e-5)      # no target: the channels read 0
    cached = ConditionalCache(paths)(view.numpy(), pos.numpy(), dc.numpy(), adc.numpy(), taus,
                                     pair.numpy(), walls.numpy())
    assert torch.allclose(cached, moved, atol=1e-5)


def gradient_reference(floor, targets, position, radius):
    """path_gradient by core.baselines.distance_to_targets over the whole map: numpy."""
    from sfda_ros.core.baselines import distance_to_targets
    dist = distance_to_targets(floor[None], targets[None])[0].astype(np.float64)
    dist[~floor] = np.inf
    dist[dist >= floor.size] = np.inf                     # never reached
    at = dist[tuple(position)]
    window = window_of(dist, position, 2 * radius + 1, np.inf)
    if not np.isfinite(at):
        return np.zeros_like(window)
    return np.where(np.isfinite(window), np.clip((at - window) / radius, -1, 1), -1.0)


def test_path_gradient_points_along_the_path_over_the_whole_map():
    from sfda_ros.core.model import path_gradient
    rng = np.random.default_rng(5)
    floor = rng.random((6, 40, 23)) > 0.25
    targets = rng.random((6, 2, 40, 23)) > 0.998
    positions = np.stack([rng.integers(0, 40, 6), rng.integers(0, 23, 6)], 1)
    targets[0] = False                                    # nothing to reach: 0 everywhere
    floor[1] = True                                       # a wall with one door, far off:
    floor[1, 20, :] = False
    floor[1, 20, 22] = True
    targets[1] = False
    targets[1, :, 30, 2] = True
    positions[1] = (2, 2)
    positions[2] = (0, 0)                                 # a corner: cells off the map
    floor[np.arange(6), positions[:, 0], positions[:, 1]] = True
    got = path_gradient(torch.from_numpy(floor), torch.from_numpy(targets),
                        torch.from_numpy(positions), 3).numpy()
    assert got.shape == (6, 2, 7, 7)
    assert (got[0] == 0).all()
    for m in range(6):
        for t in range(2):
            np.testing.assert_allclose(got[m, t], gradient_reference(
                floor[m], targets[m, t], positions[m], 3), atol=1e-6)
    # beyond any window of frontier_paths (68 steps round by the door), the way there still
    # reads: +y (toward the door) is a step nearer, -y a step farther
    assert got[1, 0, 3, 4] == pytest.approx(1 / 3) and got[1, 0, 3, 2] == pytest.approx(-1 / 3)
    assert (got[2, :, :3, :] == -1).all()                 # off the map


def test_path_gradients_join_the_local_channels_and_start_ignored():
    net = context_net('both', scales=(3,), frontier_paths=True)
    both = context_net('both', scales=(3,), frontier_paths=True, path_gradients=True)
    assert both.n_view_channels == net.n_view_channels + 2
    view, pos, dc, adc, own, walls, taus = map_inputs((24, 12), b=4)
    team = torch.rand(own.shape, generator=torch.Generator().manual_seed(7))
    pair = torch.stack([own, team], 2)
    windows = both.context_windows(pos, dc, adc, pair, walls)
    assert windows.shape == (1, 4, 3 + 2 + 2, 7, 7)
    assert torch.equal(windows[:, :, :5], net.context_windows(pos, dc, adc, pair, walls))
    for b in range(4):
        floor = walls[0, b].numpy() < 0.5
        stale = floor & (team[0, b].numpy() < 0.5)      # the team's memory
        lowest = adc[0, b][walls[0, b] < 0.5].min().item()
        for t, area in enumerate((dc[0, b].numpy() > 0, adc[0, b].numpy() <= lowest)):
            np.testing.assert_allclose(windows[0, b, 5 + t].numpy(), gradient_reference(
                floor, stale & area, pos[0, b].numpy(), 3), atol=1e-6)
    want, moved = zero_started_then_moved(net, both, view, pos, dc, adc, taus, pair, walls)
    assert not torch.allclose(moved, want)
    cached = ConditionalCache(both)(view.numpy(), pos.numpy(), dc.numpy(), adc.numpy(), taus,
                                    pair.numpy(), walls.numpy())
    assert torch.allclose(cached, moved, atol=1e-5)


def test_object_paths_lead_round_walls_and_teammates_to_the_objects_in_view():
    from sfda_ros.core.observation import local_views
    net = context_net('both', scales=(3,), frontier_paths=True, path_gradients=True)
    objects_net = context_net('both', scales=(3,), frontier_paths=True, path_gradients=True,
                              object_paths=True)
    assert objects_net.n_view_channels == net.n_view_channels + 2
    _, _, dc, adc, own, _, taus = map_inputs((24, 12), b=4)
    rng = np.random.default_rng(8)
    wall_map = rng.random((24, 12)) < 0.15
    objects = rng.random((1, 24, 12)) < 0.1
    wall_map[:11], objects[0, :11] = False, False
    wall_map[5, :8] = True                                # agent 0 at (3, 3), its one object
    objects[0, 6, 3] = True                               # at (6, 3), 13 steps round by y = 8
    positions = np.array([[[3, 3], [0, 11], [3, 4], [13, 6]]])  # agent 2 stands in the way
    positions[0, 3] = np.argwhere(~wall_map)[150]
    wall_map[tuple(positions[0].T)] = False
    objects[0][tuple(positions[0].T)] = False
    objects &= ~wall_map
    view = torch.from_numpy(local_views(wall_map, objects, positions))         # (1, 4, 6, 7, 7)
    pos = torch.from_numpy(positions)
    walls = torch.from_numpy(wall_map).float().expand(1, 4, 24, 12).clone()
    dc[0, 0] = 1.0                                        # agent 0: the whole map is its DC
    team = torch.rand(own.shape, generator=torch.Generator().manual_seed(9))
    pair = torch.stack([own, team], 2)
    with pytest.raises(ValueError, match='needs the local view'):
        objects_net.context_windows(pos, dc, adc, pair, walls)
    windows = objects_net.context_windows(pos, dc, adc, pair, walls, view)
    assert windows.shape == (1, 4, 3 + 2 + 2 + 2, 7, 7)
    assert torch.equal(windows[:, :, :7], net.context_windows(pos, dc, adc, pair, walls))
    for b in range(4):
        at = positions[0, b]
        in_view = np.zeros((24, 12), bool)
        in_view[max(at[0] - 3, 0):at[0] + 4, max(at[1] - 3, 0):at[1] + 4] = True
        others = np.zeros((24, 12), bool)
        for j in range(4):
            if j != b:
                others[tuple(positions[0, j])] = in_view[tuple(positions[0, j])]
        passable = ~wall_map & ~others
        lowest = adc[0, b][walls[0, b] < 0.5].min().item()
        for t, area in enumerate((dc[0, b].numpy() > 0, adc[0, b].numpy() <= lowest)):
            np.testing.assert_allclose(windows[0, b, 7 + t].numpy(), gradient_reference(
                passable, objects[0] & in_view & area & ~wall_map, at, 3), atol=1e-6)
    toward = windows[0, 0, 7].numpy()
    # the way round the wall goes +y, but agent 2 stands there and reads as a wall: the
    # shortest path left starts +x, along the wall (13 steps, 14 from -x or -y)
    assert toward[4, 3] == pytest.approx(1 / 3) and toward[3, 4] == -1.0
    assert toward[2, 3] == pytest.approx(-1 / 3) and toward[3, 2] == pytest.approx(-1 / 3)
    assert toward[5, 3] == -1.0 and toward[6, 3] == 1.0   # the wall; the object, 13 nearer
    want, moved = zero_started_then_moved(net, objects_net, view, pos, dc, adc, taus, pair,
                                          walls)
    assert not torch.allclose(moved, want)
    cached = ConditionalCache(objects_net)(view.numpy(), pos.numpy(), dc.numpy(), adc.numpy(),
                                           taus, pair.numpy(), walls.numpy())
    assert torch.allclose(cached, moved, atol=1e-5)


def test_a_map_independent_brain_acts_and_maps_saliency_on_its_map():
    from sfda_ros.core.brains import ModelBrain
    from sfda_ros.core.dc import aggregate_adc, named_dc
    from sfda_ros.core.world import load_world
    config = Config.from_dict({'game': {'agent_channels': 'self_others'},
                               'model': {'memory': 'seen', 'local_planes': True,
                                         'working_grid': [20, 10], 'map_stream': True,
                                         'cond_dim': 16}})
    torch.manual_seed(0)
    net = build_model(config, (20, 10), 4, n_members=1)
    brain = ModelBrain(net, config, 0, 'cpu')
    for spec in ('procedural/rooms/40x20/1', 'procedural/hall/23x13/2'):
        world = load_world(spec)
        dcs = np.stack([named_dc(n, world.shape) for n in ('entire', 'half0', 'half1')])
        positions = np.asarray(world.start_cells[:3])
        action = brain.act(1, world.walls, np.zeros(world.shape, bool), positions, dcs[1],
                           aggregate_adc(dcs)[1])
        assert 0 <= action < 4
        maps = brain.saliency_maps()
        assert set(maps) == {'position', 'dc', 'adc', 'memory', 'map'}
        assert all(grid.shape == world.shape for grid in maps.values())
