"""Threshold test in the Tianshou manner: on the tiny map the learner beats random clearly.

The run is seeded, but a seeded run is fixed only on one CPU: another CPU's floating-point
paths make training take another course. At 160 episodes that course decided the test (an
AMD EPYC here learned 17.4-18.8 objects on seeds 0-2 against random's 14.7, where the 1.5x bar
is 22), so the run is 320 episodes long, where the bar is well below what it learns (seeds
0-3 on that machine: 42.9, 28.9, 44.2, 27.6 objects; docs/NOTES.md). Evaluation plays with
epsilon 0.05 (Tianshou's eps_test for DQN-family agents) on `entire` DCs, against the scripted
random policy on the same episodes.
"""

import os

import numpy as np
import torch

from sfda_ros.core.agent import act
from sfda_ros.core.baselines import make_scripted_policy
from sfda_ros.core.config import load_config
from sfda_ros.core.dc import named_dc
from sfda_ros.core.model import Planes
from sfda_ros.core.replay import PlaneTable
from sfda_ros.core.rollout import run_episodes
from sfda_ros.training.train import Trainer

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TINY = os.path.join(ROOT, 'config', 'train', 'tiny.yaml')
LEARNING = ['game.n_agents=2', 'game.n_objects=10', 'learner.lr=0.003', 'learner.batch_size=64',
            'learner.eps_decay=0.93', 'train.episodes=320', 'train.checkpoint_every=1000']


def network_act(net, shape, epsilon, seed):
    rng = np.random.default_rng(seed)
    generator = torch.Generator().manual_seed(seed)
    dc_table, adc_table = PlaneTable(shape), PlaneTable(shape)

    def act_fn(game):
        obs = game.observe()
        dc = torch.as_tensor(dc_table.ids(game.dcs))
        adc = torch.as_tensor(adc_table.ids(game.adcs))
        return act(net, obs.local_view, obs.positions, Planes(dc_table.tensor(), dc),
                   Planes(adc_table.tensor(), adc), epsilon, 4, rng, generator)
    return act_fn


def test_learner_collects_clearly_more_than_random(tmp_path):
    config = load_config(TINY, LEARNING)
    trainer = Trainer(config, str(tmp_path / 'run'), progress=False)
    trainer.run()
    world = trainer.world
    dcs = np.stack([named_dc('entire', world.shape)] * config.game.n_agents)
    learned = run_episodes(world, config.game, dcs,
                           network_act(trainer.learner.online, world.shape, 0.05, 0), 16,
                           seed=1000)
    scripted = make_scripted_policy('random', 0)
    baseline = run_episodes(world, config.game, dcs,
                            lambda g: scripted.act(g.walls, g.objects, g.positions, g.dcs),
                            16, seed=1000)
    print('learned', learned.team_objects.mean(), learned.team_reward.mean(),
          'random', baseline.team_objects.mean(), baseline.team_reward.mean())
    assert learned.team_objects.mean() > 1.5 * baseline.team_objects.mean()
    assert learned.team_reward.mean() > baseline.team_reward.mean() + 10
