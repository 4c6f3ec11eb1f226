"""Checkpoints: weights_only round trip, load_policy from the file alone, clear errors."""

import os

import pytest
import torch

from sfda_ros.core.agent import Learner
from sfda_ros.core.checkpoint import (CheckpointError, FORMAT_VERSION, load_checkpoint,
                                      load_policy, save_checkpoint)
from sfda_ros.core.config import Config
from sfda_ros.core.model import Planes

GRID = (9, 7)


def config(shared=False, kind='sfda7'):
    return Config.from_dict({'game': {'map': 'tiny', 'n_objects': 8},
                             'model': {'kind': kind, 'embed_dim': 16, 'n_heads': 2,
                                       'cond_patch': 3, 'dueling_hidden': 16},
                             'learner': {'shared_params': shared}})


def test_round_trip_weights_only_and_load_policy(tmp_path):
    cfg = config()
    learner = Learner(cfg, GRID, 6)
    path = tmp_path / 'a.pt'
    save_checkpoint(path, cfg, learner.online, {'learner': learner.state_dict()})
    raw = torch.load(path, weights_only=True)
    assert raw['version'] == FORMAT_VERSION and raw['model_kind'] == 'sfda7'
    assert raw['config'] == cfg.to_dict()
    loaded_cfg, nets = load_policy(path)
    assert loaded_cfg == cfg and len(nets) == 4
    torch.manual_seed(1)
    view = torch.rand(1, 2, 6, 7, 7)
    positions = torch.tensor([[[2, 3], [4, 4]]])
    planes = Planes(torch.ones(1, *GRID), torch.zeros(1, 2, dtype=torch.int64))
    taus = torch.rand(1, 2, 4)
    for i, net in enumerate(nets):
        assert net.n_members == 1
        expected = learner.online(view.expand(4, -1, -1, -1, -1), positions.expand(4, -1, -1),
                                  Planes(planes.table, planes.index.expand(4, -1)),
                                  Planes(planes.table, planes.index.expand(4, -1)),
                                  taus.expand(4, -1, -1))[i:i + 1]
        assert torch.allclose(net(view, positions, planes, planes, taus), expected, atol=1e-5)
    assert not any(os.path.basename(p).endswith('.tmp') for p in os.listdir(tmp_path))


def test_shared_checkpoint_gives_one_network(tmp_path):
    cfg = config(shared=True, kind='sfda6')
    learner = Learner(cfg, GRID, 6)
    save_checkpoint(tmp_path / 's.pt', cfg, learner.online)
    _, nets = load_policy(tmp_path / 's.pt')
    assert len(nets) == 4 and all(n is nets[0] for n in nets) and nets[0].kind == 'sfda6'


def test_errors_name_the_path_and_the_problem(tmp_path):
    missing = tmp_path / 'missing.pt'
    with pytest.raises(CheckpointError, match='does not exist'):
        load_policy(missing)
    corrupt = tmp_path / 'corrupt.pt'
    corrupt.write_bytes(b'not a checkpoint at all')
    with pytest.raises(CheckpointError, match='corrupt.pt.*cannot be read'):
        load_checkpoint(corrupt)
    foreign = tmp_path / 'foreign.pt'
    torch.save({'model_weights': {}}, foreign)
    with pytest.raises(CheckpointError, match='not an sfda_ros checkpoint'):
        load_checkpoint(foreign)
    cfg = config()
    learner = Learner(cfg, GRID, 6)
    good = tmp_path / 'good.pt'
    save_checkpoint(good, cfg, learner.online)
    truncated = tmp_path / 'truncated.pt'
    truncated.write_bytes(good.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match='cannot be read'):
        load_checkpoint(truncated)
    data = torch.load(good, weights_only=True)
    data['version'] = 99
    torch.save(data, tmp_path / 'v99.pt')
    with pytest.raises(CheckpointError, match='version 99'):
        load_checkpoint(tmp_path / 'v99.pt')
    data['version'] = FORMAT_VERSION
    data['weights'] = {k: v[:, :1] for k, v in data['weights'].items()}
    torch.save(data, tmp_path / 'shapes.pt')
    with pytest.raises(CheckpointError, match='do not fit'):
        load_policy(tmp_path / 'shapes.pt')
    data = torch.load(good, weights_only=True)
    data['config']['model']['kind'] = 'sfda9'
    torch.save(data, tmp_path / 'badcfg.pt')
    with pytest.raises(CheckpointError, match='invalid config'):
        load_checkpoint(tmp_path / 'badcfg.pt')


def test_export_policy_is_small_and_loadable(tmp_path):
    from sfda_ros.core.checkpoint import export_policy
    cfg = config()
    learner = Learner(cfg, GRID, 6)
    full = tmp_path / 'full.pt'
    save_checkpoint(full, cfg, learner.online, {'learner': learner.state_dict(),
                                                'counters': {'episodes': 7}})
    small = tmp_path / 'small.pt'
    counters = export_policy(full, small, {'note': 'test'})
    assert counters == {'episodes': 7, 'note': 'test'}
    assert os.path.getsize(small) < os.path.getsize(full) / 2
    _, nets = load_policy(small)
    assert torch.equal(nets[2].state_dict()['phi.weight'][0],
                       learner.online.state_dict()['phi.weight'][2])


def test_one_checkpoint_error_for_the_core_and_the_nodes():
    """The ROS layer raises and catches the core's class (a light module: no torch import)."""
    import subprocess
    import sys
    from sfda_ros.core import checkpoint, errors
    assert checkpoint.CheckpointError is errors.CheckpointError
    out = subprocess.run([sys.executable, '-c', 'import sys, sfda_ros.core.errors; '
                          'print("torch" in sys.modules)'], capture_output=True, text=True,
                         timeout=60, cwd=os.path.dirname(os.path.dirname(os.path.dirname(
                             os.path.abspath(__file__)))))
    assert out.stdout.strip() == 'False', out.stderr
