"""Train sfDA6-IQN / sfDA7-IQN on the vectorized object collection game (no ROS needed).

    train --config config/train/sfda7_iqn.yaml [--set section.key=value ...]
          [--device cpu|cuda] [--resume CKPT] [--run-dir DIR] [--no-progress]

Each round plays n_envs episodes in parallel; every agent of every environment draws its DC
per episode: uniformly from train.dc_set (train.dc_sampler 'uniform', paper Fig. 8) or from
the richer mixture of core/dc_sampler.py ('rich'). train.init_from warm-starts the networks
from another checkpoint's weights. Acting is batched over all B * N agents. One
vector step adds B * N transitions to the replay; learner.updates_per_step gradient steps
follow it once learner.warmup_steps environment steps have been played.

Run directory: config.yaml (resolved), progress.csv (one row per episode), tb/ (TensorBoard),
checkpoints/ckpt_<episode>.pt (the last train.keep_checkpoints), best.pt (weights only: the
highest mean team reward per episode between two checkpoints; reward rather than objects so
that the random early episodes, which collect some objects but collide a lot, never win),
last.pt, and replay.pt (the replay buffer of
last.pt, for an exact resume).

Ctrl-C (SIGINT) or SIGTERM: the current round of n_envs episodes finishes, a checkpoint is
written and train exits 0, so `--resume RUN_DIR/last.pt` goes on exactly; a second signal stops
at once (nothing after the last checkpoint is kept).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import glob
import math
import os
import shutil
import signal
import sys
import time

import numpy as np
import torch

from sfda_ros.core.agent import act, Learner
from sfda_ros.core.checkpoint import (atomic_torch_save, CheckpointError, load_checkpoint,
                                      save_checkpoint)
from sfda_ros.core.config import Config, load_config, save_config
from sfda_ros.core.dc_sampler import DCSampler
from sfda_ros.core.game import Game, GameError
from sfda_ros.core.model import (adapt_weights, CONTEXT_CHANNELS, map_independent_start,
                                 PATH_CHANNELS, PATH_FEATURES, Planes, start_with_new_streams,
                                 stream_width)
from sfda_ros.core.observation import n_local_channels
from sfda_ros.core.replay import PlaneTable, ReplayBuffer
from sfda_ros.core.world import load_world, WorldError

# Compact the plane tables when they hold more planes than this (only the 'rich' sampler
# gets there: the paper's DC set gives at most 5 DCs and a few dozen ADCs).
PLANE_TABLE_COMPACT_AT = 6000
CSV_FIELDS = ('episode', 'env', 'env_steps', 'objects', 'reward', 'objects_in_dc',
              'collisions', 'loss', 'epsilon', 'env_steps_per_s', 'wall_s')


@dataclasses.dataclass
class RunState:
    """The counters of a training run that a checkpoint saves (its training['counters']) and a
    resume restores; the rest of an exact resume (weights, optimiser, random generators,
    buffers) is saved beside them. wall_s: training wall seconds before this process; cpu_s:
    the CPU seconds of the training processes before this one (user + system, all threads;
    kept by `imitate`, 0 where a run did not count them)."""

    round: int = 0
    episodes: int = 0
    best_reward: float = -math.inf
    wall_s: float = 0.0
    cpu_s: float = 0.0
    OPTIONAL = ('best_reward', 'cpu_s')  # counters older checkpoints may lack (defaults apply)

    def saved(self, wall_s: float, cpu_s: float | None = None) -> dict:
        """The counters as saved, with the training wall (and CPU) seconds up to now."""
        cpu = self.cpu_s if cpu_s is None else float(cpu_s)
        return dataclasses.asdict(dataclasses.replace(self, wall_s=float(wall_s), cpu_s=cpu))

    @classmethod
    def restored(cls, counters: dict):
        """From a checkpoint's counters; one without a field this class has is refused."""
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [n for n in names if n not in counters and n not in cls.OPTIONAL]
        if missing:
            raise CheckpointError(f"the checkpoint's training counters lack {missing}")
        return cls(**{n: counters[n] for n in names if n in counters})


@dataclasses.dataclass
class TrainState(RunState):
    """`train`'s counters (RunState)."""

    env_steps: int = 0
    epsilon: float = 1.0
    update_credit: float = 0.0        # fractional updates owed (learner.updates_per_step)
    last_sync: int = 0                # env_steps at the last target-network sync


class Trainer:
    """The training loop; `run()` plays rounds until train.episodes episodes are done."""

    def __init__(self, config: Config, run_dir: str, device: str | None = None,
                 resume: str | None = None, progress: bool = True):
        if config.model.memory or config.model.local_planes:
            raise CheckpointError('model.memory / model.local_planes: the IQN trainer keeps no '
                                  'seen memory in its replay and encodes the target planes '
                                  'once; train such a network with imitate (its '
                                  'imitation.td_weight fine-tunes it on the reward)')
        self.config = config
        self.run_dir = run_dir
        self.device = torch.device(device or config.train.device)
        self.progress = progress
        self.stop_requested = False       # set by a signal: save after this round and stop
        t = config.train
        if t.threads > 0:
            torch.set_num_threads(t.threads)
        torch.manual_seed(t.seed)                       # network initialisation
        self.rng = np.random.default_rng([t.seed, 1])   # DC draws, exploration, replay sampling
        self.world = load_world(config.game.map, config.game.cell_size)
        g = config.game
        self.n_envs = t.n_envs
        self.game = Game(self.world, g, n_envs=t.n_envs, seed=t.seed)
        self.n_channels = n_local_channels(g.n_agents, g.agent_channels)
        self.learner = Learner(config, self.world.shape, self.n_channels, self.device)
        self.replay = ReplayBuffer(config.learner.replay_capacity, g.n_agents,
                                   self.n_channels, g.view_size)
        self.dc_table = PlaneTable(self.world.shape)
        self.adc_table = PlaneTable(self.world.shape)
        self.dc_sampler = DCSampler(t.dc_sampler, t.dc_set, self.world.object_area,
                                    g.n_agents, t.dc_open_share)
        self.dc_table.ids(self.dc_sampler.library)   # ids 0.. are dc_set, in its order
        self.rounds_total = math.ceil(t.episodes / t.n_envs)
        self.state = TrainState(epsilon=config.learner.eps_start)
        self.window_rewards: list[float] = []
        self.losses: list[float] = []
        os.makedirs(os.path.join(run_dir, 'checkpoints'), exist_ok=True)
        if resume:
            self._resume(resume)
        elif t.init_from:
            self._warm_start(t.init_from)
        save_config(config, os.path.join(run_dir, 'config.yaml'))
        self.csv_path = os.path.join(run_dir, 'progress.csv')
        if not os.path.exists(self.csv_path) or self.state.episodes == 0:
            with open(self.csv_path, 'w', newline='', encoding='utf-8') as stream:
                csv.writer(stream).writerow(CSV_FIELDS)
        self.writer = None

    # ------------------------------------------------------------------ one round
    def _round(self) -> dict:
        """Play n_envs episodes in parallel, learning along; returns the round's figures."""
        cfg = self.config
        lc = cfg.learner
        b = self.n_envs
        if len(self.dc_table) + len(self.adc_table) > PLANE_TABLE_COMPACT_AT:
            self._compact_plane_tables()
        dcs = self.dc_sampler.draw(self.rng, b)
        self.game.reset(dcs)
        dc_ids = self.dc_table.ids(dcs)
        adc_ids = self.adc_table.ids(self.game.adcs)
        dc_table = self.dc_table.tensor(self.device)
        adc_table = self.adc_table.tensor(self.device)
        is_sfda7 = cfg.model.kind == 'sfda7'
        obs = self.game.observe(np.uint8)
        view, positions = obs.local_view, obs.positions
        objects = np.zeros(b, dtype=np.int64)
        in_dc = np.zeros(b, dtype=np.int64)
        collisions = np.zeros(b, dtype=np.int64)
        reward = np.zeros(b, dtype=np.float64)
        losses = []
        while not self.game.done:
            actions = act(self.learner.online, view, positions, Planes(dc_table, dc_ids),
                          Planes(adc_table, adc_ids) if is_sfda7 else None, self.state.epsilon,
                          lc.n_action_quantiles, self.rng, self.learner.generator,
                          self.device)
            result = self.game.step(actions)
            nxt = self.game.observe(np.uint8)
            # The episode's last step (t = H) is a truncation: stored like any other, it
            # bootstraps from s' (the game has no terminal state).
            self.replay.add(view, positions, dc_ids, adc_ids, actions, result.rewards,
                            nxt.local_view, nxt.positions)
            objects += result.collected.sum(axis=1)
            in_dc += result.collected_in_dc.sum(axis=1)
            collisions += result.collided.sum(axis=1)
            reward += result.rewards.sum(axis=1)
            view, positions = nxt.local_view, nxt.positions
            self.state.env_steps += b
            if self.state.env_steps >= lc.warmup_steps:
                self.state.update_credit += lc.updates_per_step
                while self.state.update_credit >= 1.0:
                    batch = self.replay.sample(lc.batch_size, self.learner.n_members, self.rng,
                                               self.device)
                    losses.append(self.learner.update(batch, dc_table, adc_table))
                    self.state.update_credit -= 1.0
            if self.state.env_steps - self.state.last_sync >= lc.target_sync_episodes * \
                    cfg.game.episode_steps:
                self.learner.sync_target()
                self.state.last_sync = self.state.env_steps
        self.state.round += 1
        self.state.episodes += b
        epsilon_used = self.state.epsilon
        self.state.epsilon = max(lc.eps_end, self.state.epsilon * lc.eps_decay ** b)
        return {'objects': objects, 'reward': reward, 'in_dc': in_dc,
                'collisions': collisions, 'epsilon': epsilon_used,
                'loss': float(np.mean(losses)) if losses else float('nan')}

    # ------------------------------------------------------------------ main loop
    def run(self) -> dict:
        from torch.utils.tensorboard import SummaryWriter
        self.writer = SummaryWriter(os.path.join(self.run_dir, 'tb'))
        if self.state.episodes == 0:
            self.writer.add_text('config', '```\n' + repr(self.config.to_dict()) + '\n```')
        start = time.time()
        start_steps = self.state.env_steps
        bar = None
        if self.progress:
            from tqdm import tqdm
            bar = tqdm(total=self.rounds_total * self.n_envs, initial=self.state.episodes,
                       unit='ep', dynamic_ncols=True, file=sys.stderr)
        ckpt_every = self.config.train.checkpoint_every
        last_round = {}
        try:
            while self.state.round < self.rounds_total:
                episodes_before = self.state.episodes
                last_round = self._round()
                wall = self.state.wall_s + time.time() - start
                sps = (self.state.env_steps - start_steps) / max(1e-9, time.time() - start)
                self._log(last_round, episodes_before, sps, wall)
                self.window_rewards.extend(last_round['reward'].tolist())
                if bar is not None:
                    bar.update(self.n_envs)
                    bar.set_postfix(objects=f"{last_round['objects'].mean():.1f}",
                                    eps=f"{last_round['epsilon']:.3f}", sps=f'{sps:.0f}')
                crossed = self.state.episodes // ckpt_every > episodes_before // ckpt_every
                if crossed or self.state.round == self.rounds_total or self.stop_requested:
                    self.save(wall)
                if self.stop_requested:
                    break
        finally:
            if bar is not None:
                bar.close()
            self.writer.close()
        wall = self.state.wall_s + time.time() - start
        return {'episodes': self.state.episodes, 'env_steps': self.state.env_steps,
                'updates': self.learner.updates, 'wall_s': wall,
                'last_objects_mean': float(last_round['objects'].mean()) if last_round else None,
                'run_dir': self.run_dir}

    def _log(self, figures: dict, episodes_before: int, sps: float, wall: float) -> None:
        rows = []
        for env in range(self.n_envs):
            rows.append([episodes_before + env + 1, env, self.state.env_steps,
                         int(figures['objects'][env]), float(figures['reward'][env]),
                         int(figures['in_dc'][env]), int(figures['collisions'][env]),
                         figures['loss'], figures['epsilon'], round(sps, 2), round(wall, 2)])
        with open(self.csv_path, 'a', newline='', encoding='utf-8') as stream:
            csv.writer(stream).writerows(rows)
        if self.state.round % max(1, self.config.train.log_every) == 0:
            step = self.state.env_steps
            w = self.writer
            w.add_scalar('episode/objects', float(figures['objects'].mean()), step)
            w.add_scalar('episode/reward', float(figures['reward'].mean()), step)
            w.add_scalar('episode/objects_in_dc', float(figures['in_dc'].mean()), step)
            w.add_scalar('episode/collisions', float(figures['collisions'].mean()), step)
            if not math.isnan(figures['loss']):
                w.add_scalar('train/loss', figures['loss'], step)
            w.add_scalar('train/epsilon', figures['epsilon'], step)
            w.add_scalar('train/env_steps_per_s', sps, step)

    # ------------------------------------------------------------------ checkpoints
    def training_state(self, wall: float) -> dict:
        return {
            'learner': self.learner.state_dict(),
            'counters': self.state.saved(wall),
            'rng': self.rng.bit_generator.state,
            'game_rngs': [r.bit_generator.state for r in self.game.rngs],
            'game_episode': self.game.episode,
            'dc_table': self.dc_table.state_dict(),
            'adc_table': self.adc_table.state_dict(),
            'torch_rng': torch.get_rng_state(),
        }

    def save(self, wall: float) -> str:
        """Write ckpt_<episode>.pt, last.pt, maybe best.pt, and replay.pt; prune old ones."""
        t = self.config.train
        window = self.window_rewards
        score = float(np.mean(window)) if window else -math.inf
        self.window_rewards = []
        if score > self.state.best_reward:
            self.state.best_reward = score
            save_checkpoint(os.path.join(self.run_dir, 'best.pt'), self.config,
                            self.learner.online,
                            {'counters': {'episodes': self.state.episodes,
                                          'env_steps': self.state.env_steps,
                                          'reward_mean': score}})
        state = self.training_state(wall)
        path = save_periodic(self.run_dir, self.state.episodes, self.config,
                             self.learner.online,
                             state)
        if t.save_replay:
            atomic_torch_save({'episodes': self.state.episodes,
                               'replay': self.replay.state_dict()},
                              os.path.join(self.run_dir, 'replay.pt'))
        return path

    def _compact_plane_tables(self) -> None:
        """Drop DC / ADC planes the replay no longer holds (the dc_set planes stay first)."""
        size = len(self.replay)
        library = np.arange(len(self.dc_sampler.library))
        dc_remap = self.dc_table.compact(np.concatenate(
            [library, self.replay.dc_id[:size].reshape(-1)]))
        adc_remap = self.adc_table.compact(self.replay.adc_id[:size])
        self.replay.remap_planes(dc_remap, adc_remap)
        self.learner.forget_target_planes()

    def _warm_start(self, path: str) -> None:
        warm_start(self.learner.online, self.config, path, self.device)
        self.learner.sync_target()

    def _resume(self, path: str) -> None:
        data = load_checkpoint(path, self.device)
        state = data.get('training')
        if not state or 'learner' not in state:
            raise CheckpointError(f'checkpoint {path!r} holds no training state to resume from')
        self.learner.load_state_dict(state['learner'])
        self.state = TrainState.restored(state['counters'])
        self.rng.bit_generator.state = state['rng']
        if len(state['game_rngs']) != len(self.game.rngs):
            raise CheckpointError(f'checkpoint {path!r} was trained with '
                                  f"{len(state['game_rngs'])} environments, not {self.n_envs}")
        for r, s in zip(self.game.rngs, state['game_rngs']):
            r.bit_generator.state = s
        self.game.episode = state['game_episode']
        self.dc_table.load_state_dict(state['dc_table'])
        self.adc_table.load_state_dict(state['adc_table'])
        torch.set_rng_state(state['torch_rng'])
        replay_path = os.path.join(take_up_run(path, self.run_dir), 'replay.pt')
        replay = None
        if os.path.exists(replay_path):
            replay = torch.load(replay_path, weights_only=True)
        if replay is not None and replay['episodes'] == self.state.episodes:
            self.replay.load_state_dict(replay['replay'])
        else:
            print(f'warning: no replay buffer saved at episode {self.state.episodes} next to '
                  f'{path}; '
                  'resuming with an empty replay (not an exact resume)', file=sys.stderr)
        trim_progress(self.run_dir, self.state.episodes, CSV_FIELDS)


def save_periodic(run_dir: str, episodes: int, config: Config, net, state: dict) -> str:
    """Write RUN_DIR/checkpoints/ckpt_<episodes>.pt and last.pt with the resume `state`, keep
    the last train.keep_checkpoints periodic ones; returns the periodic path."""
    path = os.path.join(run_dir, 'checkpoints', f'ckpt_{episodes:07d}.pt')
    save_checkpoint(path, config, net, state)
    save_checkpoint(os.path.join(run_dir, 'last.pt'), config, net, state)
    periodic = sorted(glob.glob(os.path.join(run_dir, 'checkpoints', 'ckpt_*.pt')))
    for old in periodic[:-max(1, config.train.keep_checkpoints)]:
        os.unlink(old)
    return path


def checkpoint_run_dir(path: str) -> str:
    """The run directory a checkpoint belongs to (RUN/last.pt, RUN/checkpoints/ckpt_*.pt)."""
    folder = os.path.dirname(os.path.abspath(path))
    return os.path.dirname(folder) if os.path.basename(folder) == 'checkpoints' else folder


def take_up_run(path: str, run_dir: str) -> str:
    """Resuming checkpoint `path` into `run_dir`: where its buffers are (its own run
    directory), and a run_dir other than that one starts with a copy of its progress.csv."""
    source = checkpoint_run_dir(path)
    progress = os.path.join(source, 'progress.csv')
    target = os.path.join(run_dir, 'progress.csv')
    if os.path.abspath(source) != os.path.abspath(run_dir) and os.path.exists(progress) and \
            not os.path.exists(target):
        os.makedirs(run_dir, exist_ok=True)
        shutil.copyfile(progress, target)
    return source


def trim_progress(run_dir: str, last: int, fields) -> None:
    """Drop the rows of RUN_DIR/progress.csv logged after the resumed checkpoint (first column
    above `last`); the header becomes `fields`."""
    csv_path = os.path.join(run_dir, 'progress.csv')
    if not os.path.exists(csv_path):
        return
    with open(csv_path, newline='', encoding='utf-8') as stream:
        rows = list(csv.reader(stream))
    kept = [list(fields)] + [r for r in rows[1:] if int(r[0]) <= last]
    with open(csv_path, 'w', newline='', encoding='utf-8') as stream:
        csv.writer(stream).writerows(kept)


def warm_start(net, config: Config, path: str, device='cpu',
               source_name: str = 'train.init_from') -> dict:
    """Load the online weights of checkpoint `path` into `net` (built from `config`); returns
    the loaded checkpoint (its training counters say what the source had been through).

    The source may be independent learners with the paper's per-agent view while `config`
    trains one shared network on the N-independent 'self_others' view: its weights are
    adapted by core.model.adapt_weights (learner 0's network, "others" channel = mean of
    the per-agent ones). A memory may go from 'seen' to 'team' or back (the same weights), or
    from either to 'both' (a new team stream whose phi rows start at zero:
    core.model.start_with_new_streams); model.context_scales, model.frontier_paths,
    model.path_gradients and model.object_paths may be added (with the memory going to 'both'
    or not), their channels' first weights zero; the path channels come in that order, so one
    is added only to a network without those after it.
    Everything else (model, team size) must match; CheckpointError if not, its message
    naming the checkpoint as `source_name` (the setting or option it came from).
    """
    data = load_checkpoint(path, device)
    source = data['config_object']
    layout_change = (source.game.agent_channels, source.learner.shared_params) != \
        (config.game.agent_channels, config.learner.shared_params)
    if config.model.working_grid and not source.model.working_grid:
        # a fixed-map network starting a map-independent one (core.model.map_independent_start)
        same = dataclasses.replace(source.model, working_grid=config.model.working_grid,
                                   map_stream=config.model.map_stream,
                                   cond_dim=config.model.cond_dim)
        if same != config.model or stream_width(source.model) != stream_width(config.model) \
                or layout_change:
            raise CheckpointError(f'{source_name} {path!r}: only model.working_grid and '
                                  'model.map_stream may differ from this config, and the '
                                  'stream width must stay (set model.cond_dim)')
        try:
            net.load_state_dict(map_independent_start(data['weights'], net))
        except (RuntimeError, ValueError) as exc:
            raise CheckpointError(f'{source_name} {path!r}: weights do not fit: {exc}') \
                from exc
        return data
    to_both = config.model.memory == 'both' and source.model.memory in ('seen', 'team')
    add_context = bool(config.model.context_scales) and not source.model.context_scales
    added = {name: getattr(config.model, name) and not getattr(source.model, name)
             for name in PATH_FEATURES}
    for k, name in enumerate(PATH_FEATURES):
        later = [after for after in PATH_FEATURES[k + 1:] if getattr(source.model, after)]
        if added[name] and later:
            raise CheckpointError(f'{source_name} {path!r}: model.{name} cannot be added to '
                                  f'a network that has model.{later[0]} (its channels come '
                                  'first)')
    if to_both or add_context or any(added.values()):
        # new inputs whose first weights are zero: a team stream beside the memory stream,
        # context channels, path channels (core.model.start_with_new_streams)
        same = dataclasses.replace(
            source.model, memory='both' if to_both else source.model.memory,
            context_scales=config.model.context_scales if add_context else
            source.model.context_scales,
            **{name: added[name] or getattr(source.model, name) for name in PATH_FEATURES})
        if same != config.model or source.game.n_agents != config.game.n_agents or \
                layout_change or stream_width(source.model) != stream_width(config.model):
            raise CheckpointError(f'{source_name} {path!r}: only model.context_scales '
                                  '(added), model.frontier_paths, model.path_gradients and '
                                  'model.object_paths (added) and model.memory '
                                  "(to 'both') may differ from this config, the team size and "
                                  'the stream width must stay (set model.cond_dim)')
        new_channels = (CONTEXT_CHANNELS * len(config.model.context_scales) * add_context
                        + PATH_CHANNELS * sum(added.values()))
        try:
            net.load_state_dict(start_with_new_streams(
                data['weights'], net, ('team',) if to_both else (), new_channels))
        except (RuntimeError, ValueError) as exc:
            raise CheckpointError(f'{source_name} {path!r}: weights do not fit: {exc}') \
                from exc
        return data
    source_model = source.model
    if {source_model.memory, config.model.memory} == {'seen', 'team'}:
        # the same weights
        source_model = dataclasses.replace(source_model, memory=config.model.memory)
    if source_model != config.model or source.game.n_agents != config.game.n_agents:
        raise CheckpointError(f'{source_name} {path!r}: its model or team size differs '
                              'from this config')
    weights = data['weights']
    try:
        if layout_change:
            if source.learner.shared_params and not config.learner.shared_params:
                raise ValueError('a shared network cannot start independent learners')
            weights = adapt_weights(weights, source.game.agent_channels,
                                    source.game.n_agents, net, config.game.agent_channels)
        net.load_state_dict(weights)
    except (RuntimeError, ValueError, KeyError) as exc:
        raise CheckpointError(f'{source_name} {path!r}: weights do not fit: {exc}') \
            from exc
    return data


def run_until_signalled(trainer, prog: str, n_envs: int) -> tuple[dict | None, int]:
    """trainer.run() with SIGINT / SIGTERM asking it to stop after the current round (it
    sets trainer.stop_requested and checkpoints); a second signal stops at once.

    Returns (the run's summary, 0), or (None, 130) after a second signal.
    """
    def on_signal(signum, _frame):
        if trainer.stop_requested:
            raise KeyboardInterrupt
        trainer.stop_requested = True
        print(f'{prog}: {signal.Signals(signum).name}: finishing this round of '
              f'{n_envs} episodes, then a checkpoint (again: stop now)',
              file=sys.stderr, flush=True)
    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return trainer.run(), 0
    except KeyboardInterrupt:
        print(f'{prog}: stopped; the last checkpoint is the one to resume from',
              file=sys.stderr)
        return None, 130
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def default_run_dir(config: Config) -> str:
    stamp = time.strftime('%Y%m%d_%H%M%S')
    return os.path.join(config.train.run_dir, f'{config.model.kind}_iqn_s{config.train.seed}_'
                                              f'{stamp}')


def parse_args(argv=None, prog: str = 'train',
               description: str = __doc__.split('\n')[0]) -> argparse.Namespace:
    """The command line of `train` (and of `imitate`, which takes the same options)."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument('--config', help='training YAML (config/train/*.yaml)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='SECTION.KEY=VALUE', help='override a config value (repeatable)')
    parser.add_argument('--device', choices=('cpu', 'cuda'), help='overrides train.device')
    parser.add_argument('--map', help='overrides game.map: a map name, an ASCII map YAML or a '
                        'nav2 map_server YAML (PGM / PNG image)')
    parser.add_argument('--cell-size', type=float, metavar='METRES',
                        help='overrides game.cell_size (map_server maps: metres per cell)')
    parser.add_argument('--resume', metavar='CKPT', help='resume from a checkpoint (its config '
                        'is used; --set may change e.g. train.episodes)')
    parser.add_argument('--run-dir', help='run directory (default: <train.run_dir>/<name>, or '
                        "the resumed checkpoint's run directory)")
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = parser.parse_args(argv)
    if not args.config and not args.resume:
        parser.error('one of --config or --resume is required')
    if args.map is not None:
        args.overrides.append(f'game.map={args.map}')
    if args.cell_size is not None:
        args.overrides.append(f'game.cell_size={args.cell_size}')
    return args


def resolve_run(args: argparse.Namespace, prog: str) -> tuple[Config, str] | None:
    """(config, run directory) of a command line, or None after printing why not (exit 2)."""
    from sfda_ros.core.config import ConfigError
    try:
        if args.resume:
            config = load_checkpoint(args.resume)['config_object']
            if args.overrides:
                config = config.with_overrides(args.overrides)
            run_dir = args.run_dir or checkpoint_run_dir(args.resume)
        else:
            config = load_config(args.config, args.overrides)
            run_dir = args.run_dir or default_run_dir(config)
        if args.device:
            config = config.with_overrides([f'train.device={args.device}'])
    except (ConfigError, CheckpointError) as exc:
        print(f'{prog}: {exc}', file=sys.stderr)
        return None
    if config.train.device == 'cuda' and not torch.cuda.is_available():
        print(f'{prog}: --device cuda but no CUDA device is available', file=sys.stderr)
        return None
    return config, run_dir


def trainer_main(args: argparse.Namespace, prog: str, trainer_class, stopped, done) -> int:
    """The main() of `train` and `imitate`: resolve the run, build the trainer, run it until
    done or signalled, and say so; `stopped(summary)` / `done(summary)` word the last lines."""
    resolved = resolve_run(args, prog)
    if resolved is None:
        return 2
    config, run_dir = resolved
    os.makedirs(run_dir, exist_ok=True)
    try:
        trainer = trainer_class(config, run_dir, resume=args.resume,
                                progress=not args.no_progress)
    except (CheckpointError, GameError, WorldError) as exc:
        print(f'{prog}: {exc}', file=sys.stderr)
        return 2
    print(f'{prog}: run directory {run_dir}', file=sys.stderr)
    summary, status = run_until_signalled(trainer, prog, config.train.n_envs)
    if summary is None:
        return status
    if trainer.stop_requested:
        last = os.path.join(run_dir, 'last.pt')
        print(f'{prog}: stopped after {stopped(summary)}; resume with --resume {last}',
              file=sys.stderr)
    print(f'{prog}: done, {done(summary)}', file=sys.stderr)
    return 0


def main(argv=None) -> int:
    return trainer_main(
        parse_args(argv), 'train', Trainer,
        lambda s: f'episode {s["episodes"]}',
        lambda s: f"{s['episodes']} episodes, {s['env_steps']} env steps, {s['updates']} "
                  f"updates in {s['wall_s']:.0f} s; last objects/episode "
                  f"{s['last_objects_mean']}")


if __name__ == '__main__':
    sys.exit(main())
