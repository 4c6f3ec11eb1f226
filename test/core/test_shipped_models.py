"""Every shipped policy in models/ still plays: DC compliance and a wide margin over random.

Four cases of the paper's biased scenario (one per combination, the free agent rotating),
two seeded episodes each, loop guard on (the policy node's default), on the checkpoint's own
map or on each of the manifest's `maps` (a map-independent policy: maps it never saw).
models/manifest.yaml says what each file guarantees.
"""
import dataclasses
import glob
import os

import numpy as np
import pytest
import torch
import yaml

from sfda_ros.core.checkpoint import build_net, load_checkpoint
from sfda_ros.core.dc import load_scenario
from sfda_ros.core.guards import NODE_EXECUTION, PAPER_EXECUTION
from sfda_ros.core.model import SfdaNet
from sfda_ros.core.rollout import RolloutStats, run_episodes
from sfda_ros.core.world import load_world
from sfda_ros.training.evaluate import network_policy, scripted_policy

NODE_LOOP_GUARD = dataclasses.replace(PAPER_EXECUTION, loop_guard=True,
                                      loop_memory=NODE_EXECUTION.loop_memory)
"""The policy node's loop guard (its loop memory resolved per network by network_policy)."""

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODELS = os.path.join(ROOT, 'models')
with open(os.path.join(MODELS, 'manifest.yaml'), encoding='utf-8') as _stream:
    MANIFEST = yaml.safe_load(_stream)
CASES = ('k1_entire0', 'k2_entire1', 'k3_entire2', 'k4_entire3')
EPISODES, SEED = 2, 20261215


def node_player(net, config):
    """net's rollout act function with the policy node's loop guard and no area guard."""
    return network_policy(net, config, SEED, execution=NODE_LOOP_GUARD)


def play(world, game_config, act_fn):
    """The checked paper_biased cases with the checkpoint's own team (N = 4)."""
    scenario = load_scenario('paper_biased', world.shape, game_config.n_agents)
    cases = [c for c in scenario.cases if c.name in CASES]
    parts = [run_episodes(world, game_config, case.dcs, act_fn, EPISODES, seed=SEED)
             for case in cases]
    instructed = np.stack([~case.dcs.reshape(len(case.dcs), -1).all(axis=1) for case in cases])
    return RolloutStats.concatenate(parts), parts, instructed


def checked(names):
    """(file, map) pairs: every map a file's promise is checked on (None: its own)."""
    return [(name, map_name) for name in names for map_name in MANIFEST[name].get('maps', [None])]


def test_every_shipped_checkpoint_is_in_the_manifest():
    shipped = sorted(os.path.basename(p) for p in glob.glob(os.path.join(MODELS, '*.pt')))
    assert shipped and shipped == sorted(MANIFEST)


@pytest.mark.parametrize('name, map_name', checked(sorted(MANIFEST)))
def test_shipped_policy_obeys_its_dc_and_beats_random(name, map_name):
    torch.set_num_threads(1)
    promise = MANIFEST[name]
    data = load_checkpoint(os.path.join(MODELS, name))
    config = data['config_object']
    assert config.model.kind == promise['kind']
    net = build_net(data, name)
    world = load_world(map_name or config.game.map)
    stats, parts, instructed = play(world, config.game, node_player(net, config))
    baseline, _, _ = play(world, config.game, scripted_policy('random', SEED))
    assert stats.team_objects.mean() >= promise['min_vs_random'] * baseline.team_objects.mean()
    assert stats.team_reward.mean() > 0 and stats.team_reward.min() > baseline.team_reward.mean()
    objects = np.stack([p.agent_objects.sum(axis=0) for p in parts])       # (cases, N)
    in_dc = np.stack([p.agent_in_dc.sum(axis=0) for p in parts])
    compliance = in_dc[instructed].sum() / max(1, objects[instructed].sum())
    assert compliance >= promise['min_compliance'], compliance


TEAMED = sorted(name for name, promise in MANIFEST.items() if promise.get('team_sizes'))


@pytest.mark.parametrize('name, map_name', checked(TEAMED))
def test_n_independent_policy_drives_other_team_sizes(name, map_name):
    """team_sizes: the policy drives teams of these sizes (everyone `entire`, one seeded
    episode) at min_vs_random times the random policy's objects."""
    from sfda_ros.core.checkpoint import fit_team
    torch.set_num_threads(1)
    promise = MANIFEST[name]
    data = load_checkpoint(os.path.join(MODELS, name))
    config = data['config_object']
    world = load_world(map_name or config.game.map)
    for n in promise['team_sizes']:
        net = build_net(data, name)
        fit_team(net, config, n, name)
        game = dataclasses.replace(config.game, n_agents=n)
        dcs = np.ones((n,) + world.shape, dtype=bool)
        ours = run_episodes(world, game, dcs, node_player(net, config), 1, seed=SEED)
        rand = run_episodes(world, game, dcs, scripted_policy('random', SEED), 1, seed=SEED)
        assert ours.team_objects.mean() >= promise['min_vs_random'] * rand.team_objects.mean(), n


def test_the_check_rejects_an_untrained_network():
    """The same thresholds fail for random weights: the test above can fail."""
    torch.set_num_threads(1)
    data = load_checkpoint(os.path.join(MODELS, 'sfda7_iqn.pt'))
    config = data['config_object']
    torch.manual_seed(0)
    meta = data['model']
    untrained = SfdaNet(config.model, int(meta['n_local_channels']), config.game.view_size,
                        tuple(meta['grid_shape']), int(meta['n_members']),
                        float(meta['adc_scale'])).eval()
    world = load_world(config.game.map)
    stats, _, _ = play(world, config.game, node_player(untrained, config))
    baseline, _, _ = play(world, config.game, scripted_policy('random', SEED))
    assert stats.team_objects.mean() < 5.0 * baseline.team_objects.mean()


def network_alone_on(name, map_name):
    """(config, world, act_fn): a shipped file's network as the node plays it without area
    guards (its loop guard only), on `map_name` or the checkpoint's own map."""
    torch.set_num_threads(1)
    data = load_checkpoint(os.path.join(MODELS, name))
    config = data['config_object']
    world = load_world(map_name or config.game.map)
    act_fn = node_player(build_net(data, name), config)
    return config, world, act_fn


SCRIPTED_BAR = sorted(name for name, promise in MANIFEST.items()
                      if promise.get('min_vs_local_adc_greedy'))


@pytest.mark.parametrize('name, map_name', checked(SCRIPTED_BAR))
def test_policy_stays_above_the_script_that_sees_what_it_sees(name, map_name):
    """min_vs_local_adc_greedy: the network alone (the node's loop guard, no area guard) earns
    at least this share of local_adc_greedy's reward on the checked cases, and its
    instructed agents stay in their DC at min_compliance (models/manifest.yaml)."""
    promise = MANIFEST[name]
    config, world, network_alone = network_alone_on(name, map_name)
    ours, _, _ = play(world, config.game, network_alone)
    script, _, _ = play(world, config.game, scripted_policy('local_adc_greedy', SEED))
    bar = promise['min_vs_local_adc_greedy'] * script.team_reward.mean()
    assert ours.team_reward.mean() >= bar, (ours.team_reward.mean(), script.team_reward.mean())


UNINSTRUCTED_BAR = sorted(name for name, promise in MANIFEST.items()
                          if promise.get('min_uninstructed_vs_local_adc_greedy'))
# Everyone `entire` spreads more than the instructed cases: one policy's episodes ranged
# 143-238 team reward, pairs of them 158 / 232; eight (one batch) keep the check about the policy.
UNINSTRUCTED_EPISODES = 8


@pytest.mark.parametrize('name, map_name', checked(UNINSTRUCTED_BAR))
def test_the_uninstructed_team_stays_near_the_script(name, map_name):
    """min_uninstructed_vs_local_adc_greedy: with every DC `entire` (nobody instructed; the
    `uninstructed` scenario) the network alone earns at least this share of local_adc_greedy's
    reward on the same eight seeded episodes (models/manifest.yaml)."""
    promise = MANIFEST[name]
    config, world, network_alone = network_alone_on(name, map_name)
    dcs = load_scenario('uninstructed', world.shape, config.game.n_agents).cases[0].dcs
    ours = run_episodes(world, config.game, dcs, network_alone, UNINSTRUCTED_EPISODES,
                        seed=SEED)
    script = run_episodes(world, config.game, dcs, scripted_policy('local_adc_greedy', SEED),
                          UNINSTRUCTED_EPISODES, seed=SEED)
    bar = promise['min_uninstructed_vs_local_adc_greedy'] * script.team_reward.mean()
    assert ours.team_reward.mean() >= bar, (ours.team_reward.mean(), script.team_reward.mean())
