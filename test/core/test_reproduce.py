"""reproduce: train -> export -> evaluate over seeds, resumable, on CPU and (if present) CUDA."""
import json
import os

import pytest
import torch

from sfda_ros.core.checkpoint import load_policy
from sfda_ros.training.reproduce import main, mean_and_se

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TINY = os.path.join(ROOT, 'config', 'train', 'tiny.yaml')
QUICK = ['train.episodes=4', 'train.n_envs=4', 'game.episode_steps=20',
         'learner.warmup_steps=20', 'train.checkpoint_every=4', 'learner.replay_capacity=400']
SCENARIO = """name: tiny_case
cases:
  - name: one
    dcs: [entire, {rect: [0, 0, 4, 6]}, {rect: [4, 0, 8, 6]}, entire]
"""


def pipeline(tmp_path, device, overrides=QUICK):
    scenario = tmp_path / 'tiny_case.yaml'
    scenario.write_text(SCENARIO)
    args = ['--config', TINY, '--run-dir', str(tmp_path / 'run'), '--export',
            str(tmp_path / 'policy.pt'), '--out', str(tmp_path / 'out'), '--scenario',
            str(scenario), '--episodes', '2', '--seeds', '1', '2', '--loop-guard', '--heatmaps',
            '--device', device, '--no-progress'] + [x for o in overrides for x in ('--set', o)]
    return main(args)


def check_outputs(tmp_path, episodes):
    config, nets = load_policy(tmp_path / 'policy.pt')
    assert len(nets) == config.game.n_agents
    with open(tmp_path / 'out' / 'summary.json') as stream:
        summary = json.load(stream)
    assert summary['episodes'] == episodes
    for mode in ('greedy', 'loop guard'):
        figures = summary['summary'][mode]['tiny_case']
        assert figures['seeds'] == 2 and figures['episodes_per_seed'] == 2
    assert (tmp_path / 'out' / 'greedy_seed2.json').exists()
    assert (tmp_path / 'out' / 'heatmaps_loop_guard' / 'tiny_case.png').exists()
    assert 'loop guard' in (tmp_path / 'out' / 'summary.md').read_text()


def test_cpu_pipeline_end_to_end_and_resumes(tmp_path):
    assert pipeline(tmp_path, 'cpu') == 0
    check_outputs(tmp_path, 4)
    # the same command with more episodes continues the run from last.pt
    assert pipeline(tmp_path, 'cpu', QUICK[1:] + ['train.episodes=8']) == 0
    check_outputs(tmp_path, 8)
    (tmp_path / 'out' / 'summary.json').unlink()
    assert main(['--evaluate-only', '--export', str(tmp_path / 'policy.pt'), '--out',
                 str(tmp_path / 'out'), '--scenario', str(tmp_path / 'tiny_case.yaml'),
                 '--episodes', '2', '--seeds', '1', '2', '--loop-guard', '--dc-guard']) == 0
    check_outputs(tmp_path, 8)
    with open(tmp_path / 'out' / 'summary.json') as stream:
        modes = json.load(stream)['summary']
    guarded = modes['dc guard']['tiny_case']
    assert guarded['seeds'] == 2 and guarded['instructed_compliance'][0] > 0.9, guarded
    # only the guarded modes, into a fresh folder
    assert main(['--evaluate-only', '--export', str(tmp_path / 'policy.pt'), '--out',
                 str(tmp_path / 'gap'), '--scenario', str(tmp_path / 'tiny_case.yaml'),
                 '--episodes', '1', '--seeds', '1', '2', '--gap-guard', '--no-greedy',
                 '--jobs', '2']) == 0
    with open(tmp_path / 'gap' / 'summary.json') as stream:
        summary = json.load(stream)['summary']
    assert list(summary) == ['gap guard'] and summary['gap guard']['tiny_case']['seeds'] == 2
    with pytest.raises(SystemExit):
        main(['--evaluate-only', '--export', str(tmp_path / 'policy.pt'), '--out',
              str(tmp_path / 'gap'), '--no-greedy'])
    assert main(['--evaluate-only', '--export', str(tmp_path / 'nope.pt'), '--out',
                 str(tmp_path / 'out')]) == 2


@pytest.mark.skipif(not torch.cuda.is_available(), reason='no CUDA device on this machine')
def test_cuda_pipeline_end_to_end(tmp_path):
    assert pipeline(tmp_path, 'cuda') == 0
    check_outputs(tmp_path, 4)


@pytest.mark.skipif(torch.cuda.is_available(), reason='a CUDA device is present')
def test_cuda_without_a_device_stops_before_any_work(tmp_path, capsys):
    assert pipeline(tmp_path, 'cuda') == 2
    assert 'no CUDA device' in capsys.readouterr().err
    assert not (tmp_path / 'run').exists()


def test_mean_and_standard_error():
    assert mean_and_se([2.0]) == (2.0, 0.0)
    mean, se = mean_and_se([1.0, 3.0])
    assert mean == 2.0 and se == pytest.approx(1.0)


@pytest.mark.skipif(torch.cuda.is_available(), reason='a CUDA device is present')
def test_gpu_script_runs_reproduce_and_stops_cleanly_without_cuda(tmp_path):
    import subprocess
    import sys
    out = subprocess.run(['bash', os.path.join(ROOT, 'scripts', 'reproduce_gpu.sh')],
                         capture_output=True, text=True, timeout=300, cwd=ROOT,
                         env={**os.environ, 'PY': sys.executable, 'SEEDS': '1'})
    assert out.returncode == 2
    assert 'reproduce: --device cuda but no CUDA device is available' in out.stderr
