"""compare: the product figures of a checkpoint beside the scripts, over held-out seeds."""
import json

import torch

from sfda_ros.core.checkpoint import save_checkpoint
from sfda_ros.core.config import Config
from sfda_ros.core.model import build_model
from sfda_ros.training.compare import main, mean_se


def test_mean_and_standard_error_over_seeds():
    assert mean_se([1.0, 3.0]) == (2.0, 1.0)
    assert mean_se([None, 2.0]) == (2.0, 0.0) and mean_se([None]) == (None, None)


def test_the_default_player_keeps_even_an_untrained_network_in_its_dc(tmp_path, capsys):
    """The node's default execution (DC guard on) holds the instructed agents of an untrained
    network to their DCs; alone the network wanders out."""
    torch.manual_seed(0)
    config = Config.from_dict({'game': {'agent_channels': 'self_others'},
                               'learner': {'shared_params': True}})
    path = tmp_path / 'untrained.pt'
    save_checkpoint(path, config, build_model(config, (49, 25), 4))
    out = tmp_path / 'figures.json'
    assert main(['--checkpoint', str(path), '--scenario', 'rects', '--seeds', '3', '4',
                 '--episodes-per-seed', '2', '--players', 'default', 'network alone',
                 'local_adc_greedy', '--json', str(out)]) == 0
    text = capsys.readouterr().out
    assert '**rects** (2 seeds x 4 episodes)' in text and '| local_adc_greedy |' in text
    results = json.loads(out.read_text())['rects']
    default = [r['instructed_compliance'] for r in results['default']]
    alone = [r['instructed_compliance'] for r in results['network alone']]
    assert all(c is None or c >= 0.99 for c in default), default
    assert min(c for c in alone if c is not None) < 0.99, alone
    script = [r['reward_mean'] for r in results['local_adc_greedy']]
    assert min(script) > 100, script


def test_a_missing_checkpoint_exits_2(tmp_path, capsys):
    assert main(['--checkpoint', str(tmp_path / 'none.pt')]) == 2
    assert 'none.pt' in capsys.readouterr().err
