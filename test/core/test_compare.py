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
    network to their DCs: what they collect outside lies on their shortest way in (the object
    rule never costs a step, core.guards); alone the network wanders out."""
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
    assert all(c is None or c >= 0.9 for c in default), default           # 0.95 on both
    assert max(c for c in alone if c is not None) < 0.5, alone             # 0.17-0.29
    script = [r['reward_mean'] for r in results['local_adc_greedy']]
    assert min(script) > 100, script


def test_a_missing_checkpoint_exits_2(tmp_path, capsys):
    assert main(['--checkpoint', str(tmp_path / 'none.pt')]) == 2
    assert 'none.pt' in capsys.readouterr().err


def test_split_players_take_the_scouts_move_in_one_situation_and_the_networks_in_the_other():
    """Each split player moves as the scout where it sees an object of the area (or where it
    does not) and as the network alone elsewhere; twins of both, seeded alike, check it."""
    import numpy as np
    from sfda_ros.core.baselines import LocalScriptedPolicy
    from sfda_ros.core.dc import load_scenario
    from sfda_ros.core.game import Game
    from sfda_ros.core.world import load_world
    from sfda_ros.training.compare import act_fn, network_player, NETWORK_ALONE
    torch.manual_seed(0)
    config = Config.from_dict({'game': {'agent_channels': 'self_others'},
                               'learner': {'shared_params': True}})
    net = build_model(config, (49, 25), 4).eval()
    world = load_world('central_room')
    dcs = load_scenario('three_quadrants', world.shape, 4).cases[0].dcs
    for player, scout_in_view in (('scout in view, network exploring', True),
                                  ('network in view, scout exploring', False)):
        game = Game(world, config.game, n_envs=2, seed=5)
        game.reset(np.broadcast_to(dcs, (2,) + dcs.shape).copy())
        split = act_fn(player, net, config, seed=7)
        network = network_player(net, config, NETWORK_ALONE, seed=7)
        scout = LocalScriptedPolicy('local_adc_scout', 7, config.game.view_size)
        took = {True: 0, False: 0}
        for _ in range(60):
            actions = split(game)
            mine = network(game)
            cost, sees = scout.plan(game.walls, game.objects, game.positions, game.dcs,
                                    game.adcs)
            scouts = scout.choose(cost)
            want = np.where(sees == scout_in_view, scouts, mine)
            assert np.array_equal(actions, want)
            took[True] += int((sees == scout_in_view).sum())
            took[False] += int((sees != scout_in_view).sum())
            game.step(actions)
        assert took[True] > 0 and took[False] > 0, took     # both situations came up
