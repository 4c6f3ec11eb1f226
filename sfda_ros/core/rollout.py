"""Rollouts of any policy on fixed DCs: per-episode team figures and per-agent heatmaps.

Shared by the scripted-baseline table and the evaluator, so every figure is counted one way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from sfda_ros.core.config import GameConfig
from sfda_ros.core.game import Game
from sfda_ros.core.loops import LoopCounter
from sfda_ros.core.world import World

ActFn = Callable[[Game], np.ndarray]
"""Maps the game (B environments) to (B, N) actions."""


@dataclass(frozen=True, eq=False)
class RolloutStats:
    """Figures of E episodes; arrays are per episode (E,) or per episode and agent (E, N)."""

    team_objects: np.ndarray
    """(E,) objects collected by the team (inside or outside the DCs)."""
    team_reward: np.ndarray
    """(E,) summed rewards of the team."""
    agent_objects: np.ndarray
    """(E, N) objects collected by each agent."""
    agent_in_dc: np.ndarray
    """(E, N) objects each agent collected inside its own DC."""
    agent_collisions: np.ndarray
    """(E, N) blocked moves of each agent."""
    heatmaps: np.ndarray
    """(N, X, Y) where each agent collected, summed over the episodes."""
    agent_wall_push_steps: np.ndarray
    """(E, N) steps each agent spent pushing into a wall or agent again (core/loops.py)."""
    agent_cycle_steps: np.ndarray
    """(E, N) steps each agent spent in a 2-cycle without collecting (core/loops.py)."""

    @property
    def compliance(self) -> np.ndarray:
        """(N,) share of each agent's collections that were inside its DC (nan if none)."""
        total = self.agent_objects.sum(axis=0)
        with np.errstate(invalid='ignore', divide='ignore'):
            return np.where(total > 0, self.agent_in_dc.sum(axis=0) / total, np.nan)

    @staticmethod
    def concatenate(parts: list['RolloutStats']) -> 'RolloutStats':
        """Pool the episodes of several rollouts (e.g. the 16 biased cases)."""
        per_episode = ('team_objects', 'team_reward', 'agent_objects', 'agent_in_dc',
                       'agent_collisions', 'agent_wall_push_steps', 'agent_cycle_steps')
        return RolloutStats(heatmaps=sum(p.heatmaps for p in parts),
                            **{f: np.concatenate([getattr(p, f) for p in parts])
                               for f in per_episode})


def run_episodes(world: World, game_config: GameConfig, dcs: np.ndarray, act: ActFn,
                 episodes: int, seed: int = 0, n_envs: int | None = None,
                 schedule=(), recorder=None) -> RolloutStats:
    """Play `episodes` episodes with the DCs (N, X, Y), `n_envs` at a time.

    `schedule`: dc.ScheduledDCs re-assignments; each takes effect at its state (before the
    agents act on it). Environments are seeded with (seed, episode index), so a figure does not
    depend on n_envs. `recorder`: a core.animation.EpisodeRecorder (start, before_step, step,
    end per batch), which draws environment 0's episode.
    """
    n_envs = min(episodes, n_envs or episodes)
    n_agents = game_config.n_agents
    rows = {k: [] for k in ('objects', 'reward', 'in_dc', 'collisions', 'pushes', 'cycles')}
    heatmaps = np.zeros((n_agents,) + world.shape, dtype=np.int64)
    for first in range(0, episodes, n_envs):
        ids = list(range(first, min(first + n_envs, episodes)))
        game = Game(world, game_config, n_envs=len(ids), seed=seed, env_ids=ids)
        game.reset(np.broadcast_to(dcs, (len(ids),) + dcs.shape))
        objects = np.zeros((len(ids), n_agents), dtype=np.int64)
        reward = np.zeros((len(ids), n_agents))
        in_dc = np.zeros_like(objects)
        collisions = np.zeros_like(objects)
        changes = {change.step: change.dcs for change in schedule}
        loops = LoopCounter(game.positions)
        if recorder is not None:
            recorder.start(game)
        while not game.done:
            if game.t in changes:
                game.set_dcs(changes[game.t])
            actions = act(game)
            if recorder is not None:
                recorder.before_step(game)
            result = game.step(actions)
            if recorder is not None:
                recorder.step(game, actions, result)
            objects += result.collected
            in_dc += result.collected_in_dc
            collisions += result.collided
            reward += result.rewards
            loops.update(result.positions, result.collided, result.collected)
            env, agent = np.nonzero(result.collected)
            np.add.at(heatmaps, (agent, result.positions[env, agent, 0],
                                 result.positions[env, agent, 1]), 1)
        if recorder is not None:
            recorder.end(game)
        for key, value in (('objects', objects), ('reward', reward), ('in_dc', in_dc),
                           ('collisions', collisions), ('pushes', loops.wall_push_steps),
                           ('cycles', loops.cycle_steps)):
            rows[key].append(value)
    objects, reward = np.concatenate(rows['objects']), np.concatenate(rows['reward'])
    return RolloutStats(team_objects=objects.sum(axis=1), team_reward=reward.sum(axis=1),
                        agent_objects=objects, agent_in_dc=np.concatenate(rows['in_dc']),
                        agent_collisions=np.concatenate(rows['collisions']), heatmaps=heatmaps,
                        agent_wall_push_steps=np.concatenate(rows['pushes']),
                        agent_cycle_steps=np.concatenate(rows['cycles']))
