"""Evaluator: checkpoint and scripted rollouts on tiny, JSON / markdown / heatmaps, curves."""

import json
import os

import numpy as np
import pytest
import yaml

from sfda_ros.core.agent import Learner
from sfda_ros.core.checkpoint import save_checkpoint
from sfda_ros.core.config import load_config
from sfda_ros.training.evaluate import ema, main, read_curve

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TINY = os.path.join(ROOT, 'config', 'train', 'tiny.yaml')


@pytest.fixture
def tiny_checkpoint(tmp_path):
    config = load_config(TINY)
    learner = Learner(config, (9, 7), 6)
    path = tmp_path / 'tiny.pt'
    save_checkpoint(path, config, learner.online)
    return path


def test_checkpoint_evaluation_writes_json_table_and_heatmaps(tmp_path, tiny_checkpoint, capsys):
    out = tmp_path / 'out.json'
    rc = main(['--checkpoint', str(tiny_checkpoint), '--scenario', 'exp2', '--scenario',
               'paper_biased', '--episodes', '2', '--seed', '3', '--json', str(out),
               '--heatmaps', str(tmp_path / 'maps')])
    assert rc == 0
    table = capsys.readouterr().out
    assert '| sfda7-IQN | exp2 | 2 |' in table and 'paper_biased | 32 |' in table
    data = json.loads(out.read_text())
    exp2, biased = data['results']
    assert exp2['scenario'] == 'exp2' and exp2['episodes'] == 2
    assert biased['episodes'] == 16 * 2 and len(biased['cases']) == 16
    assert exp2['uninstructed_outside_share'] is None               # halves 0-2 cover the map
    assert 0.0 <= biased['uninstructed_outside_share'] <= 1.0
    for record in data['results']:
        assert {'objects_mean', 'objects_std', 'reward_mean'} <= set(record)
        assert len(record['agents']) == 4
        assert sum(a['objects'] for a in record['agents']) == pytest.approx(
            record['objects_mean'])
        for agent in record['agents']:
            assert agent['compliance'] is None or 0.0 <= agent['compliance'] <= 1.0
    assert (tmp_path / 'maps' / 'exp2.png').stat().st_size > 1000
    assert (tmp_path / 'maps' / 'paper_biased.png').exists()
    # one seed, one result
    again = tmp_path / 'again.json'
    main(['--checkpoint', str(tiny_checkpoint), '--scenario', 'exp2', '--episodes', '2',
          '--seed', '3', '--json', str(again)])
    assert json.loads(again.read_text())['results'][0] == exp2


def test_scripted_policies_greedy_beats_random(tmp_path):
    figures = {}
    for policy in ('random', 'greedy'):
        out = tmp_path / f'{policy}.json'
        assert main(['--policy', policy, '--config', TINY, '--scenario', 'exp2', '--episodes',
                     '4', '--json', str(out)]) == 0
        figures[policy] = json.loads(out.read_text())['results'][0]
    assert figures['greedy']['objects_mean'] > 2 * figures['random']['objects_mean']
    compliance = [a['compliance'] for a in figures['greedy']['agents']]
    assert min(compliance) > 0.8


def test_errors_are_reported(tmp_path, tiny_checkpoint, capsys):
    assert main(['--checkpoint', str(tmp_path / 'missing.pt')]) == 2
    assert 'does not exist' in capsys.readouterr().err
    assert main(['--checkpoint', str(tiny_checkpoint), '--scenario', 'nope']) == 2
    assert 'nope' in capsys.readouterr().err
    assert main(['--checkpoint', str(tiny_checkpoint), '--map', 'central_room']) == 2
    with pytest.raises(SystemExit):
        main(['--scenario', 'exp2'])                        # neither checkpoint nor policy
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(['--checkpoint', str(tiny_checkpoint), '--dc-guard', '--yield-steps', '-1'])
    assert exit_info.value.code == 2 and '--yield-steps -1' in capsys.readouterr().err


def test_ema_and_plot_curves(tmp_path):
    assert np.allclose(ema([5.0] * 10), 5.0)
    smoothed = ema([0.0] * 50 + [10.0] * 50, 0.9)
    assert smoothed[49] == 0.0 and 0 < smoothed[60] < 10 and smoothed[-1] > 9.9
    runs = []
    for kind in ('sfda6', 'sfda7'):
        run = tmp_path / kind
        run.mkdir()
        (run / 'config.yaml').write_text(yaml.safe_dump(
            {'model': {'kind': kind}, 'game': {'episode_steps': 200}}))
        rows = ['episode,objects,reward'] + [f'{e},{e % 7 + (kind == "sfda7")},{-e}'
                                             for e in range(1, 30)]
        (run / 'progress.csv').write_text('\n'.join(rows) + '\n')
        runs.append(str(run))
    steps, objects, label = read_curve(runs[1])
    assert steps[0] == 200 and label.startswith('sfda7-IQN') and len(objects) == 29
    out = tmp_path / 'curves.png'
    assert main(['plot-curves', *runs, '--out', str(out)]) == 0
    assert out.stat().st_size > 1000
    assert main(['plot-curves', str(tmp_path / 'none')]) == 2
    assert read_curve(runs[0], 'reward')[1][-1] == -29.0
    both = tmp_path / 'both.png'
    assert main(['plot-curves', *runs, '--out', str(both), '--metric', 'objects',
                 '--metric', 'reward']) == 0
    assert both.stat().st_size > out.stat().st_size                # two panels
    assert main(['plot-curves', *runs, '--metric', 'collisions']) == 2  # no such column


def test_epsilon_option(tmp_path, tiny_checkpoint, capsys):
    out = tmp_path / 'eps.json'
    assert main(['--checkpoint', str(tiny_checkpoint), '--scenario', 'exp2', '--episodes', '2',
                 '--epsilon', '1.0', '--json', str(out)]) == 0
    assert 'sfda7-IQN (eps 1)' in capsys.readouterr().out
    assert json.loads(out.read_text())['results'][0]['episodes'] == 2


def test_uninstructed_outside_share_counts_the_open_area():
    """pattern1-like: agent 0 entire, agents 1-2 the lower half; the open area is the upper."""
    from types import SimpleNamespace
    from sfda_ros.training.evaluate import uninstructed_outside_share
    shape = (4, 6)
    lower = np.zeros(shape, bool)
    lower[:, :3] = True
    dcs = np.stack([np.ones(shape, bool), lower, lower])
    heatmaps = np.zeros((3,) + shape, np.int64)
    heatmaps[0, 1, 4] = 3                  # entire agent: 3 in the open upper half
    heatmaps[0, 2, 1] = 1                  # ... and 1 inside the others' DCs
    heatmaps[1, 0, 0] = 7                  # instructed agents do not count
    parts = [(SimpleNamespace(dcs=dcs), SimpleNamespace(heatmaps=heatmaps))]
    assert uninstructed_outside_share(parts) == pytest.approx(0.75)
    assert uninstructed_outside_share([(SimpleNamespace(dcs=dcs[1:]), SimpleNamespace(
        heatmaps=heatmaps[1:]))]) is None            # nobody uninstructed
    covered = np.stack([np.ones(shape, bool), lower, ~lower])
    assert uninstructed_outside_share([(SimpleNamespace(dcs=covered), SimpleNamespace(
        heatmaps=heatmaps))]) is None                # no open area (exp2)


def test_zero_adc_ablation_feeds_zero_adcs(tmp_path, tiny_checkpoint, capsys):
    from sfda_ros.core.checkpoint import build_net, load_checkpoint
    from sfda_ros.core.dc import named_dc
    from sfda_ros.core.game import Game
    from sfda_ros.core.world import load_world
    from sfda_ros.training.evaluate import network_policy
    data = load_checkpoint(tiny_checkpoint)
    config, net = data['config_object'], build_net(data, str(tiny_checkpoint), 'cpu')
    world = load_world(config.game.map)
    game = Game(world, config.game, 2, 0)
    game.reset(np.stack([named_dc(n, world.shape) for n in ('entire', 'half0', 'half2', 'half3')]))
    assert game.adcs.any()

    class ZeroAdcGame:                     # the same game, its ADCs read as zeros
        def __getattr__(self, name):
            return getattr(game, name)

        @property
        def adcs(self):
            return np.zeros_like(game.adcs)
    ablated = network_policy(net, config, 0, zero_adc=True)(game)
    plain_on_zeros = network_policy(net, config, 0)(ZeroAdcGame())
    assert np.array_equal(ablated, plain_on_zeros)
    out = tmp_path / 'ablated.json'
    assert main(['--checkpoint', str(tiny_checkpoint), '--scenario', 'exp2', '--episodes', '1',
                 '--zero-adc', '--json', str(out)]) == 0
    assert 'sfda7-IQN (ADC zeroed)' in capsys.readouterr().out
    sfda6 = tmp_path / 'sfda6.pt'
    config6 = load_config(TINY, ['model.kind=sfda6'])
    save_checkpoint(sfda6, config6, Learner(config6, (9, 7), 6).online)
    assert main(['--checkpoint', str(sfda6), '--scenario', 'exp2', '--zero-adc']) == 2
    assert 'reads no ADC' in capsys.readouterr().err


def test_instructed_compliance_pools_only_agents_with_a_dc_smaller_than_the_map():
    from types import SimpleNamespace
    from sfda_ros.training.evaluate import instructed_compliance
    shape = (4, 6)
    lower = np.zeros(shape, bool)
    lower[:, :3] = True
    dcs = np.stack([np.ones(shape, bool), lower, lower])
    part = SimpleNamespace(agent_objects=np.array([[50, 10, 6], [40, 4, 0]]),
                           agent_in_dc=np.array([[50, 9, 3], [40, 4, 0]]))
    assert instructed_compliance([(SimpleNamespace(dcs=dcs), part)]) == pytest.approx(16 / 20)
    assert instructed_compliance([(SimpleNamespace(dcs=dcs[:1]), SimpleNamespace(
        agent_objects=part.agent_objects[:, :1], agent_in_dc=part.agent_in_dc[:, :1]))]) is None
