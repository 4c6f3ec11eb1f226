"""Trainer: end to end on the tiny map, determinism, exact resume, CLI errors."""

import csv
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

from sfda_ros.core.checkpoint import load_checkpoint
from sfda_ros.core.config import load_config
from sfda_ros.training.train import main, Trainer

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TINY = os.path.join(ROOT, 'config', 'train', 'tiny.yaml')
QUICK = ['train.episodes=8', 'train.n_envs=4', 'game.episode_steps=20',
         'learner.warmup_steps=20', 'train.checkpoint_every=4', 'learner.replay_capacity=400']


def run(tmp_path, name, overrides=(), resume=None):
    config = load_config(TINY, QUICK + list(overrides))
    trainer = Trainer(config, str(tmp_path / name), resume=resume, progress=False)
    trainer.run()
    return trainer


def weights(trainer):
    return {k: v.clone() for k, v in trainer.learner.online.state_dict().items()}


def assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_train_cli_end_to_end(tmp_path):
    run_dir = tmp_path / 'run'
    rc = main(['--config', TINY, '--run-dir', str(run_dir), '--no-progress']
              + [x for o in QUICK for x in ('--set', o)])
    assert rc == 0
    for name in ('config.yaml', 'progress.csv', 'last.pt', 'best.pt', 'replay.pt'):
        assert (run_dir / name).exists(), name
    assert len(os.listdir(run_dir / 'checkpoints')) == 2          # keep_checkpoints
    assert any(f.startswith('events') for f in os.listdir(run_dir / 'tb'))
    with open(run_dir / 'progress.csv', newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert [int(r['episode']) for r in rows] == list(range(1, 9))
    assert {'objects', 'reward', 'loss', 'epsilon', 'env_steps_per_s'} <= set(rows[0])
    assert int(rows[-1]['env_steps']) == 8 * 20
    assert float(rows[-1]['epsilon']) < 1.0 and rows[-1]['loss'] != 'nan'
    data = load_checkpoint(run_dir / 'last.pt')
    assert data['training']['counters']['episodes'] == 8
    assert data['config']['train']['episodes'] == 8
    assert os.path.getsize(run_dir / 'best.pt') < os.path.getsize(run_dir / 'last.pt')


def test_same_seed_same_weights_other_seed_differs(tmp_path):
    a = weights(run(tmp_path, 'a'))
    b = weights(run(tmp_path, 'b'))
    assert_same(a, b)
    c = weights(run(tmp_path, 'c', ['train.seed=1']))
    assert any(not torch.equal(a[k], c[k]) for k in a)


def test_resume_equals_uninterrupted(tmp_path):
    full = run(tmp_path, 'full')
    half = run(tmp_path, 'half', ['train.episodes=4'])
    resumed_dir = tmp_path / 'resumed'
    shutil.copytree(tmp_path / 'half', resumed_dir)
    config = load_config(TINY, QUICK)
    resumed = Trainer(config, str(resumed_dir), resume=str(resumed_dir / 'last.pt'),
                      progress=False)
    assert resumed.state.episodes == 4 and len(resumed.replay) == len(half.replay)
    resumed.run()
    assert resumed.state.episodes == 8 and resumed.state.env_steps == full.state.env_steps
    assert resumed.learner.updates == full.learner.updates
    assert resumed.state.epsilon == full.state.epsilon
    assert_same(weights(full), weights(resumed))
    with open(resumed_dir / 'progress.csv', newline='') as stream:
        assert [int(r['episode']) for r in csv.DictReader(stream)] == list(range(1, 9))


def test_cli_errors(tmp_path, capsys):
    assert main(['--config', str(tmp_path / 'nope.yaml')]) == 2
    assert 'does not exist' in capsys.readouterr().err
    assert main(['--config', TINY, '--set', 'learner.gamma=2']) == 2
    assert 'learner.gamma' in capsys.readouterr().err
    assert main(['--resume', str(tmp_path / 'missing.pt')]) == 2
    with pytest.raises(SystemExit):
        main([])


def test_module_entry_point_help():
    out = subprocess.run([sys.executable, '-m', 'sfda_ros.training.train', '--help'],
                         capture_output=True, text=True, cwd=ROOT, timeout=120,
                         env={**os.environ, 'PYTHONPATH': ROOT})
    assert out.returncode == 0 and '--resume' in out.stdout


def test_sigint_finishes_the_round_and_saves(tmp_path):
    """Ctrl-C: the round ends, a checkpoint is written at that episode, exit 0 (resumable)."""
    import signal
    import time
    run_dir = tmp_path / 'run'
    overrides = QUICK + ['train.episodes=4000', 'train.checkpoint_every=1000']
    proc = subprocess.Popen(
        [sys.executable, '-m', 'sfda_ros.training.train', '--config', TINY, '--run-dir',
         str(run_dir), '--no-progress'] + [x for o in overrides for x in ('--set', o)],
        cwd=ROOT, env={**os.environ, 'PYTHONPATH': ROOT}, stderr=subprocess.PIPE, text=True)
    csv_path = run_dir / 'progress.csv'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if csv_path.exists() and len(csv_path.read_text().splitlines()) > 8:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    with open(csv_path, newline='') as stream:
        episodes = len(list(csv.DictReader(stream)))
    assert 8 <= episodes < 4000 and episodes % 4 == 0             # whole rounds of n_envs
    assert f'stopped after episode {episodes}' in err
    assert load_checkpoint(run_dir / 'last.pt')['training']['counters']['episodes'] == episodes


def test_rich_dcs_compact_the_plane_tables_and_resume_exactly(tmp_path, monkeypatch):
    import sfda_ros.training.train as train_module
    monkeypatch.setattr(train_module, 'PLANE_TABLE_COMPACT_AT', 12)
    compactions = []
    original = Trainer._compact_plane_tables
    monkeypatch.setattr(Trainer, '_compact_plane_tables',
                        lambda self: compactions.append(1) or original(self))
    rich = ['train.dc_sampler=rich', 'learner.replay_capacity=40']
    full = run(tmp_path, 'full', rich)
    table = full.dc_table.tensor()
    assert compactions                        # 2 rounds x 4 envs x 2 agents: > 12 planes
    # after a compaction only the replay's planes (40 slots = 2 episodes of 4 envs) remain
    assert len(full.dc_table) + len(full.adc_table) <= 5 + 2 * (2 * 4 * 2)
    assert full.replay.dc_id[:len(full.replay)].max() < len(table)
    # the replay's ids still point at planes of the dc_set or drawn ones: binary planes
    assert set(np.unique(table.numpy()).tolist()) <= {0.0, 1.0}
    half = run(tmp_path, 'half', rich + ['train.episodes=4'])
    shutil.copytree(tmp_path / 'half', tmp_path / 'resumed')
    resumed = Trainer(load_config(TINY, QUICK + rich), str(tmp_path / 'resumed'),
                      resume=str(tmp_path / 'resumed' / 'last.pt'), progress=False)
    assert len(resumed.replay) == len(half.replay)
    resumed.run()
    assert_same(weights(full), weights(resumed))


def test_init_from_warm_starts_online_and_target(tmp_path, capsys):
    source = run(tmp_path, 'source')
    path = str(tmp_path / 'source' / 'last.pt')
    config = load_config(TINY, QUICK + [f'train.init_from={path}'])
    warm = Trainer(config, str(tmp_path / 'warm'), progress=False)
    assert_same(weights(source), weights(warm))
    assert_same(weights(source), {k: v for k, v in warm.learner.target.state_dict().items()})
    assert main(['--config', TINY, '--set', f'train.init_from={path}', '--set',
                 'model.embed_dim=32', '--run-dir', str(tmp_path / 'bad')]) == 2
    assert 'differs from this config' in capsys.readouterr().err
    assert main(['--config', TINY, '--set', 'train.init_from=/no/such.pt', '--run-dir',
                 str(tmp_path / 'bad2')]) == 2
    assert 'no/such.pt' in capsys.readouterr().err


def test_init_from_adapts_independent_learners_to_a_shared_n_independent_net(tmp_path, capsys):
    source = run(tmp_path, 'source')
    path = str(tmp_path / 'source' / 'last.pt')
    fleet = ['game.agent_channels=self_others', 'learner.shared_params=true']
    config = load_config(TINY, QUICK + fleet + [f'train.init_from={path}'])
    warm = Trainer(config, str(tmp_path / 'warm'), progress=False)
    mine = weights(warm)
    theirs = weights(source)
    assert mine['local_embed.weight'].shape[:2] == (1, 4)
    assert torch.equal(mine['phi.weight'], theirs['phi.weight'][:1])
    assert torch.allclose(mine['local_embed.weight'][0, 1],
                          theirs['local_embed.weight'][0, 1:-2].mean(0))
    warm.run()                                       # trains on from there
    shared = str(tmp_path / 'warm' / 'last.pt')
    assert main(['--config', TINY, '--set', f'train.init_from={shared}', '--set',
                 'game.agent_channels=self_others', '--run-dir', str(tmp_path / 'back')]) == 2
    assert 'shared network cannot start independent learners' in capsys.readouterr().err


def test_train_on_a_map_server_map(tmp_path):
    from test_maps import room, write_map
    path = write_map(tmp_path, room(90, 70), resolution=0.05)           # 4.5 m x 3.5 m
    assert main(['--config', TINY, '--map', path, '--cell-size', '0.25', '--run-dir',
                 str(tmp_path / 'run'), '--no-progress'] + sum(
                     (['--set', o] for o in QUICK), [])) == 0
    data = load_checkpoint(str(tmp_path / 'run' / 'last.pt'))
    assert data['config_object'].game.cell_size == 0.25
    assert tuple(data['model']['grid_shape']) == (18, 14)
    assert main(['--config', TINY, '--map', str(tmp_path / 'none.yaml'), '--run-dir',
                 str(tmp_path / 'bad')]) == 2
