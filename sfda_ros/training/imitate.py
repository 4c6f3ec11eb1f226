"""Privileged-teacher training of the users' policy: DAgger from the full-state adc_greedy.

    imitate --config config/train/sfda7_teacher.yaml [--set section.key=value ...]
            [--device cpu|cuda] [--resume CKPT] [--run-dir DIR] [--no-progress]

Beyond the paper (the faithful pair is trained by `train`). The student is the sfDA7 network
with the paper's observation, one network shared by all agents on the N-independent local
view, so one checkpoint drives any team size; the shipped config adds a seen memory and local
planes (model.memory, model.local_planes; docs/TRAINING.md). Each round plays
train.n_envs episodes on rich DCs (core/dc_sampler.py) for every team size of
imitation.team_sizes. In every state the teacher (imitation.teacher, which sees every object)
names its best moves; each agent's move is the teacher's with probability beta and the
student's otherwise (with the loop guard, as the policy node plays), beta decaying from
imitation.beta_start to beta_end. Every labelled agent-state joins the aggregated dataset
(DAgger), and imitation.updates_per_round gradient steps of imitation.loss follow. The result
is an ordinary checkpoint (model sfda7, IQN head) that every node and `evaluate` load.
imitation.td_weight > 0 adds IQN's n-step TD loss on the game's reward beside the labels
(DQfD-style reward fine-tuning; the aggregate then keeps each move, reward and successor), for
any student, with a memory too (`train` refuses those).

Run directory: config.yaml, progress.csv (one row per round: beta, the team figures of the
round's episodes, the student's agreement with the teacher on its own states, loss, samples
per second, the learning rate, the TD loss), checkpoints/ckpt_<episode>.pt (the last
train.keep_checkpoints), last.pt, best.pt (the highest mean team reward, between two
checkpoints, of rounds the student played almost alone: beta <= 0.05) and dataset.pt (the
aggregate at last.pt, for an exact resume).

Ctrl-C / SIGTERM: the round finishes, a checkpoint is written, exit 0; `--resume
RUN_DIR/last.pt` goes on.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import os
import sys
import time

import numpy as np
import torch

from sfda_ros.core.agent import act
from sfda_ros.core.checkpoint import (atomic_torch_save, CheckpointError, load_checkpoint,
                                      save_checkpoint)
from sfda_ros.core.config import Config, save_config
from sfda_ros.core.dc_sampler import DCSampler
from sfda_ros.core.game import Game
from sfda_ros.core.guards import Guards, NODE_EXECUTION, PAPER_EXECUTION
from sfda_ros.core.imitation import (imitation_loss, LabelledStates, make_teacher,
                                     pack_labels, teacher_labels, UNLABELLED, unpack_labels)
from sfda_ros.core.iqn import greedy_actions, iqn_target, quantile_huber_loss, select_taken
from sfda_ros.core.model import build_model, N_ACTIONS, Planes
from sfda_ros.core.observation import make_memory, memory_planes_shape, n_local_channels
from sfda_ros.core.replay import PlaneTable
from sfda_ros.core.world import load_world
from sfda_ros.training.train import (parse_args, RunState, save_periodic, take_up_run,
                                     trainer_main, trim_progress, warm_start)

PLANE_TABLE_COMPACT_AT = 6000
STUDENT_EXECUTION = dataclasses.replace(NODE_EXECUTION, dc_guard=False, gap_guard=False)
"""The student acts with the node's loop guard and no area guard: the area is what it learns
(the loop memory resolved for the student, Execution.for_network)."""
GRAD_CLIP = 10.0                # a bound against a rare huge step, not a regulariser
STUDENT_BETA = 0.05             # rounds with beta at most this count for best.pt
CSV_FIELDS = ('round', 'episodes', 'beta', 'objects', 'reward', 'objects_in_dc', 'collisions',
              'agreement', 'loss', 'dataset', 'samples_per_s', 'wall_s', 'lr', 'td_loss', 'cpu_s')


@dataclasses.dataclass
class MapSlot:
    """One training map: its games (one per team size it plays), the DAgger aggregate of its
    states and the plane tables its samples' DC / ADC ids point into."""

    world: object                     # core.world.World
    games: list                       # [(Game, DCSampler)]
    dataset: LabelledStates
    dc_table: PlaneTable
    adc_table: PlaneTable
    round_samples: int                # agent-states one round adds (LabelledStates window)


def map_teams(config: Config, n_maps: int, m: int) -> tuple[tuple[int, ...], int]:
    """The team sizes map m of n_maps plays each round and the environments per size: one map
    plays every size of imitation.team_sizes (or game.n_agents); with several, map m plays
    team_sizes[m % len] and the environments are shared out among the maps."""
    sizes = tuple(config.imitation.team_sizes) or (config.game.n_agents,)
    if n_maps > 1:
        sizes = (sizes[m % len(sizes)],)
    return sizes, max(1, config.train.n_envs // (n_maps * len(sizes)))


def student_quantiles(net, batch: dict, dc_table: torch.Tensor, adc_table: torch.Tensor,
                      taus: torch.Tensor, walls=None) -> torch.Tensor:
    """The student's quantiles (1, b, T, A) on a LabelledStates batch, whose DC / ADC ids
    point into dc_table / adc_table (U, X, Y); taus (1, b, T); walls: Planes of the map's
    walls for a network with a map stream."""
    return net(batch['local_view'], batch['positions'], Planes(dc_table, batch['dc_id']),
               Planes(adc_table, batch['adc_id']), taus, memory=batch['memory'], walls=walls)


def training_maps(config: Config) -> list[str]:
    """The maps a run plays: imitation.maps, then procedural/0 ... (imitation.procedural_maps),
    or game.map alone when neither is set."""
    im = config.imitation
    names = list(im.maps) + [f'procedural/{k}' for k in range(im.procedural_maps)]
    return names or [config.game.map]


@dataclasses.dataclass
class ImitationState(RunState):
    """`imitate`'s counters (train.RunState)."""

    samples: int = 0                  # agent-states played (labelled or not)
    beta: float = 1.0                 # the teacher's share of the moves in the next round
    values_centred: bool = False      # reward fine-tuning has rescaled the head (_centre_values)
    OPTIONAL = RunState.OPTIONAL + ('values_centred',)


class ImitationTrainer:
    """DAgger rounds until imitation.rounds are done; `run()` returns a summary."""

    def __init__(self, config: Config, run_dir: str, device: str | None = None,
                 resume: str | None = None, progress: bool = True):
        if not config.learner.shared_params:
            raise CheckpointError('imitate trains one network shared by all agents: set '
                                  'learner.shared_params: true')
        self.config = config
        self.run_dir = run_dir
        self.device = torch.device(device or config.train.device)
        self.progress = progress
        self.stop_requested = False
        t, g, im = config.train, config.game, config.imitation
        if t.threads > 0:
            torch.set_num_threads(t.threads)
        torch.manual_seed(t.seed)
        self.rng = np.random.default_rng([t.seed, 2])
        worlds = [load_world(name, g.cell_size) for name in training_maps(config)]
        self.world = worlds[0]
        self.n_channels = n_local_channels(g.n_agents, g.agent_channels)
        self.net = build_model(config, self.world.shape, self.n_channels).to(self.device)
        self.optimizer = torch.optim.Adam(trainable_parameters(self.net, im.trainable),
                                          lr=config.learner.lr, eps=config.learner.adam_eps)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(t.seed + 1)
        self.teacher = make_teacher(im.teacher, t.seed + 2, g.view_size)
        self.slots = []
        for m, world in enumerate(worlds):
            sizes, per_size = map_teams(config, len(worlds), m)
            games = []
            for k, n in enumerate(sizes):
                game_config = dataclasses.replace(g, n_agents=n)
                seed = t.seed * 1000 + m * len(sizes) + k
                games.append((Game(world, game_config, n_envs=per_size, seed=seed),
                              DCSampler(t.dc_sampler, t.dc_set, world.object_area, n,
                                        t.dc_open_share)))
            dataset = LabelledStates(im.dataset_capacity // len(worlds), self.n_channels,
                                     g.view_size,
                                     memory_planes_shape(self.config.model.memory, world.shape)
                                     if self.net.has_memory else None,
                                     transitions=im.td_weight > 0)
            self.slots.append(MapSlot(
                world, games, dataset, PlaneTable(world.shape), PlaneTable(world.shape),
                sum(game.n_envs * game.n_agents for game, _ in games) * g.episode_steps))
        self.games = [pair for slot in self.slots for pair in slot.games]
        self.state = ImitationState(beta=im.beta_start)
        self.window_rewards: list[float] = []
        os.makedirs(os.path.join(run_dir, 'checkpoints'), exist_ok=True)
        if resume:
            self._resume(resume)
        elif t.init_from:
            source = warm_start(self.net, config, t.init_from, self.device)
            # a head an earlier reward fine-tuning already put on the returns' scale stays
            # there: centring it again would shrink its gaps by the temperature once more
            counters = (source.get('training') or {}).get('counters', {})
            self.state.values_centred = bool(counters.get('values_centred', False))
        # reward fine-tuning: the TD loss's target network, synced at every round's start
        self.target = copy.deepcopy(self.net).requires_grad_(False).eval() \
            if im.td_weight > 0 else None
        save_config(config, os.path.join(run_dir, 'config.yaml'))
        self.csv_path = os.path.join(run_dir, 'progress.csv')
        if not os.path.exists(self.csv_path) or self.state.round == 0:
            with open(self.csv_path, 'w', newline='', encoding='utf-8') as stream:
                csv.writer(stream).writerow(CSV_FIELDS)

    # ------------------------------------------------------------------ one round
    def _adc_planes(self, game: Game) -> np.ndarray:
        """(B, N, X, Y) ADCs rescaled so that the network's fixed adc_scale reads them as the
        fraction of the other agents covering a cell, for any team size (as fit_team)."""
        n = game.n_agents
        return game.adcs * (self.net.adc_scale / max(1, n - 1))

    def _play(self, slot: MapSlot, game: Game, sampler: DCSampler) -> dict:
        """One episode in each of the game's environments; the map's aggregate grows."""
        b, n = game.n_envs, game.n_agents
        game.reset(sampler.draw(self.rng, b))
        self.teacher.reset()
        dc_ids = slot.dc_table.ids(game.dcs)
        adc_ids = slot.adc_table.ids(self._adc_planes(game))
        dc = Planes(slot.dc_table.tensor(self.device), dc_ids)
        adc = Planes(slot.adc_table.tensor(self.device), adc_ids)
        guards = Guards(STUDENT_EXECUTION.for_network(self.net.has_memory)
                        if self.config.imitation.loop_guard else PAPER_EXECUTION,
                        b, n, game.walls)
        seen = make_memory(self.config.model.memory, b, n, game.world.shape,
                           game.config.view_size)
        decay = self.config.model.memory_decay
        figures = {k: np.zeros(b) for k in ('objects', 'reward', 'in_dc', 'collisions')}
        agree = labelled = 0
        transitions = slot.dataset.transitions
        steps_left = game.config.episode_steps
        while not game.done:
            obs = game.observe(np.uint8)
            ages = seen.update(game.positions, game.positions, game.adcs) \
                if seen is not None else None
            best = teacher_labels(self.teacher, game.walls, game.objects, game.positions,
                                  game.dcs, game.adcs,
                                  self.config.imitation.compliant_labels)      # (B, N, A)
            avoid = guards.avoid(game.positions) if guards.active else None
            student = act(self.net, obs.local_view, obs.positions, dc, adc, 0.0,
                          self.config.learner.n_action_quantiles, self.rng, self.generator,
                          self.device, avoid,
                          None if ages is None else seen.planes(decay),
                          game.walls if self.net.has_map else None)
            has_label = best.any(-1)
            chosen = np.take_along_axis(best, student[..., None], -1)[..., 0]
            agree += int((chosen & has_label).sum())
            labelled += int(has_label.sum())
            ties = best + self.rng.random(best.shape) * 0.5
            teacher = ties.argmax(-1)
            use_teacher = has_label & (self.rng.random((b, n)) < self.state.beta)
            actions = np.where(use_teacher, teacher, student)
            guards.record(actions)
            result = game.step(actions)
            # (a dataset without transitions ignores the move, reward and steps left)
            slot.dataset.add(obs.local_view, obs.positions, dc_ids, adc_ids, pack_labels(best),
                             ages, actions, result.rewards, steps_left)
            steps_left -= 1
            figures['objects'] += result.collected.sum(1)
            figures['reward'] += result.rewards.sum(1)
            figures['in_dc'] += result.collected_in_dc.sum(1)
            figures['collisions'] += result.collided.sum(1)
            self.state.samples += b * n
        if transitions:     # the episode's last states: the successors of its last moves
            obs = game.observe(np.uint8)
            ages = seen.update(game.positions, game.positions, game.adcs) \
                if seen is not None else None
            slot.dataset.add(obs.local_view, obs.positions, dc_ids, adc_ids,
                             np.full((b, n), UNLABELLED, np.uint8), ages, to_end=0)
        figures['agree'], figures['labelled'] = agree, labelled
        return figures

    def _learn(self) -> tuple[float, float]:
        """imitation.updates_per_round gradient steps on the aggregates; the mean imitation
        and TD losses (nan where not trained). Each batch comes from one map, drawn in
        proportion to the states its aggregate holds."""
        im, lc = self.config.imitation, self.config.learner
        sizes = np.array([len(slot.dataset) for slot in self.slots], dtype=np.float64)
        if sizes.max() < im.batch_size or im.updates_per_round == 0:
            return float('nan'), float('nan')
        sizes[sizes < im.batch_size] = 0
        tables = [(slot.dc_table.tensor(self.device), slot.adc_table.tensor(self.device),
                   torch.as_tensor(np.array(slot.world.walls), dtype=torch.float32,
                                   device=self.device).unsqueeze(0)) for slot in self.slots]
        for group in self.optimizer.param_groups:
            group['lr'] = self.learning_rate()
        if self.target is not None:
            if not self.state.values_centred:
                self._centre_values()
            self.target.load_state_dict(self.net.state_dict())
        # a centred head's gaps are the TD advantages' size: the labels read them tempered,
        # with or without the TD loss
        temperature = im.td_temperature if self.state.values_centred else 1.0
        losses, td_losses = [], []
        self.net.train()
        for _ in range(im.updates_per_round):
            k = 0 if len(self.slots) == 1 else int(self.rng.choice(len(sizes),
                                                                   p=sizes / sizes.sum()))
            slot, (dc_table, adc_table, walls) = self.slots[k], tables[k]
            batch = slot.dataset.sample(im.batch_size, self.rng, self.device, im.batch_group,
                                        slot.round_samples, self.config.model.memory_decay)
            taus = torch.rand(1, im.batch_size, lc.n_quantiles, generator=self.generator,
                              device=self.device)
            wall_planes = Planes(walls, torch.zeros(1, im.batch_size, dtype=torch.int64,
                                                    device=self.device)) \
                if self.net.has_map else None
            quantiles = student_quantiles(self.net, batch, dc_table, adc_table, taus,
                                          wall_planes)                     # (1, b, T, A)
            best = unpack_labels(batch['labels'], N_ACTIONS)
            labelled = best.any(dim=-1)
            # an unlabelled sample (kept for its transition) counts as "every move is best":
            # both losses are then exactly 0 on it
            per_sample = imitation_loss(quantiles[0].mean(dim=1) / temperature,
                                        best | ~labelled[:, None], im.loss, im.margin)
            loss = per_sample.sum() / labelled.sum().clamp(min=1)
            losses.append(float(loss.detach()))
            loss = im.bc_weight * loss
            if self.target is not None:
                td = self._td_loss(slot, batch, quantiles[0], taus[0], dc_table, adc_table,
                                   wall_planes)
                td_losses.append(float(td.detach()))
                loss = loss + im.td_weight * td
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.net.parameters(), GRAD_CLIP)
            self.optimizer.step()
        self.net.eval()
        return float(np.mean(losses)), float(np.mean(td_losses)) if td_losses else float('nan')

    @torch.no_grad()
    def _centre_values(self) -> None:
        """Put a label-trained head on the returns' scale before reward fine-tuning.

        Its advantages are multiplied by imitation.td_temperature, and its value stream
        restarts as the constant mean reward / (1 - gamma) over the aggregates' moves: a
        head trained on labels alone has its values at an arbitrary level, spread widely over
        tau (the labels only ever saw their mean), which would swamp the first TD steps.
        The moves' ranking and the tempered imitation loss are unchanged.
        """
        im, lc = self.config.imitation, self.config.learner
        rewards = np.concatenate([s.dataset.rewards[:len(s.dataset)][
            s.dataset.to_end[:len(s.dataset)] > 0] for s in self.slots])
        level = float(rewards.mean()) / (1.0 - lc.gamma) if len(rewards) else 0.0
        self.net.adv2.weight.mul_(im.td_temperature)
        self.net.adv2.bias.mul_(im.td_temperature)
        self.net.value2.weight.zero_()
        self.net.value2.bias.fill_(level)
        self.state.values_centred = True

    def _td_loss(self, slot: MapSlot, batch: dict, quantiles: torch.Tensor, taus: torch.Tensor,
                 dc_table: torch.Tensor, adc_table: torch.Tensor, walls) -> torch.Tensor:
        """IQN's n-step quantile Huber loss (imitation.td_steps) of a batch's taken moves,
        averaged over the samples that have a transition.

        Args: quantiles (b, T, A) and taus (b, T) of the online network on the batch; walls:
            the wall Planes of a network with a map stream, else None.
        Returns:
            () the loss (gradient to the online network only).
        """
        im, lc = self.config.imitation, self.config.learner
        b = quantiles.shape[0]
        successor, returns, discount, valid = slot.dataset.n_step(batch['index'], im.td_steps,
                                                                  lc.gamma)
        following = slot.dataset.gather(successor, self.config.model.memory_decay, self.device)
        with torch.no_grad():
            taus_next = torch.rand(1, b, lc.n_target_quantiles, generator=self.generator,
                                   device=self.device)
            next_target = student_quantiles(self.target, following, dc_table, adc_table,
                                            taus_next, walls)[0]           # (b, T', A)
            if lc.double_dqn:
                taus_select = torch.rand(1, b, lc.n_action_quantiles, generator=self.generator,
                                         device=self.device)
                next_actions = greedy_actions(student_quantiles(
                    self.net, following, dc_table, adc_table, taus_select, walls)[0])
            else:
                next_actions = greedy_actions(next_target)
            targets = iqn_target(torch.from_numpy(returns).to(self.device), next_target,
                                 next_actions, torch.from_numpy(discount).to(self.device))
        taken = select_taken(quantiles, batch['actions'])                  # (b, T)
        per_transition = quantile_huber_loss(taken, targets, taus, lc.kappa, reduce=False)
        mask = torch.from_numpy(valid).to(self.device, per_transition.dtype)
        return (per_transition * mask).sum() / mask.sum().clamp(min=1)

    def learning_rate(self) -> float:
        """learner.lr, falling linearly to imitation.lr_end at the last round (if set)."""
        lr, end = self.config.learner.lr, self.config.imitation.lr_end
        if not end:
            return lr
        done = min(1.0, self.state.round / max(1, self.config.imitation.rounds - 1))
        return lr + (end - lr) * done

    def _round(self) -> dict:
        for slot in self.slots:
            if len(slot.dc_table) + len(slot.adc_table) > PLANE_TABLE_COMPACT_AT:
                self._compact_plane_tables(slot)
        parts = [self._play(slot, game, sampler) for slot in self.slots
                 for game, sampler in slot.games]
        figures = {k: np.concatenate([p[k] for p in parts])
                   for k in ('objects', 'reward', 'in_dc', 'collisions')}
        labelled = sum(p['labelled'] for p in parts)
        figures['agreement'] = sum(p['agree'] for p in parts) / max(1, labelled)
        figures['beta'] = self.state.beta
        figures['lr'] = self.learning_rate()
        figures['loss'], figures['td_loss'] = self._learn()
        self.state.round += 1
        self.state.episodes += len(figures['objects'])
        im = self.config.imitation
        self.state.beta = max(im.beta_end, self.state.beta * im.beta_decay)
        return figures

    # ------------------------------------------------------------------ main loop
    def run(self) -> dict:
        rounds = self.config.imitation.rounds
        start = time.time()
        cpu_start = time.process_time()
        samples_start = self.state.samples
        bar = None
        if self.progress:
            from tqdm import tqdm
            bar = tqdm(total=rounds, initial=self.state.round, unit='round', dynamic_ncols=True,
                       file=sys.stderr)
        every = self.config.train.checkpoint_every
        figures = {}
        try:
            while self.state.round < rounds:
                episodes_before = self.state.episodes
                figures = self._round()
                elapsed = time.time() - start
                wall = self.state.wall_s + elapsed
                # CPU seconds, not wall: the cost in core-hours whatever else shares the CPU
                cpu = self.state.cpu_s + time.process_time() - cpu_start
                rate = (self.state.samples - samples_start) / max(1e-9, elapsed)
                self._log(figures, rate, wall, cpu)
                if figures['beta'] <= STUDENT_BETA:
                    self.window_rewards.extend(figures['reward'].tolist())
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(reward=f"{figures['reward'].mean():.1f}",
                                    agree=f"{figures['agreement']:.2f}",
                                    beta=f"{figures['beta']:.2f}")
                crossed = self.state.episodes // every > episodes_before // every
                if crossed or self.state.round == rounds or self.stop_requested:
                    self.save(wall, cpu)
                if self.stop_requested:
                    break
        finally:
            if bar is not None:
                bar.close()
        return {'rounds': self.state.round, 'episodes': self.state.episodes,
                'samples': self.state.samples,
                'wall_s': self.state.wall_s + time.time() - start,
                'cpu_s': self.state.cpu_s + time.process_time() - cpu_start,
                'last_reward_mean': float(figures['reward'].mean()) if figures else None,
                'run_dir': self.run_dir}

    def _log(self, figures: dict, rate: float, wall: float, cpu: float) -> None:
        row = [self.state.round, self.state.episodes, round(figures['beta'], 5),
               float(figures['objects'].mean()), float(figures['reward'].mean()),
               float(figures['in_dc'].mean()), float(figures['collisions'].mean()),
               round(figures['agreement'], 4), figures['loss'],
               sum(len(slot.dataset) for slot in self.slots),
               round(rate, 1), round(wall, 1), figures['lr'], figures['td_loss'], round(cpu, 1)]
        with open(self.csv_path, 'a', newline='', encoding='utf-8') as stream:
            csv.writer(stream).writerow(row)

    # ------------------------------------------------------------------ checkpoints
    def save(self, wall: float, cpu: float | None = None) -> str:
        """Write ckpt_<episode>.pt, last.pt, maybe best.pt and dataset.pt; wall / cpu: the
        run's training wall and CPU seconds up to now."""
        if self.window_rewards:
            score = float(np.mean(self.window_rewards))
            self.window_rewards = []
            if score > self.state.best_reward:
                self.state.best_reward = score
                save_checkpoint(os.path.join(self.run_dir, 'best.pt'), self.config, self.net,
                                {'counters': {'episodes': self.state.episodes,
                                              'round': self.state.round,
                                              'reward_mean': score,
                                              'values_centred': self.state.values_centred}})
        state = {'optimizer': self.optimizer.state_dict(),
                 'counters': self.state.saved(wall, cpu),
                 'rng': self.rng.bit_generator.state,
                 'teacher_rng': self.teacher.rng.bit_generator.state,
                 'generator': self.generator.get_state(),
                 'game_rngs': [[r.bit_generator.state for r in game.rngs]
                               for game, _ in self.games],
                 'game_episodes': [game.episode for game, _ in self.games],
                 'torch_rng': torch.get_rng_state()}
        if len(self.slots) == 1:
            state['dc_table'] = self.slots[0].dc_table.state_dict()
            state['adc_table'] = self.slots[0].adc_table.state_dict()
            aggregate = {'dataset': self.slots[0].dataset.state_dict()}
        else:
            state['plane_tables'] = [[slot.dc_table.state_dict(), slot.adc_table.state_dict()]
                                     for slot in self.slots]
            aggregate = {'datasets': [slot.dataset.state_dict() for slot in self.slots]}
        # the aggregate first: a checkpoint never points at a round the dataset has not reached
        atomic_torch_save({'round': self.state.round, **aggregate},
                          os.path.join(self.run_dir, 'dataset.pt'))
        return save_periodic(self.run_dir, self.state.episodes, self.config, self.net, state)

    @staticmethod
    def _compact_plane_tables(slot: MapSlot) -> None:
        dc_used, adc_used = slot.dataset.used_plane_ids()
        slot.dataset.remap_planes(slot.dc_table.compact(dc_used),
                                  slot.adc_table.compact(adc_used))

    def _resume(self, path: str) -> None:
        data = load_checkpoint(path, self.device)
        state = data.get('training')
        if not state or 'optimizer' not in state or 'game_episodes' not in state:
            raise CheckpointError(f'checkpoint {path!r} holds no imitation state to resume '
                                  'from')
        before = data['config_object']
        new_inputs = before.model != self.config.model
        if new_inputs:
            # inputs added as train.warm_start adds them (their first weights zero); the
            # aggregate holds planes, not features, so it serves the new network as it is
            warm_start(self.net, self.config, path, self.device, '--resume')
        else:
            self.net.load_state_dict(data['weights'])
        changes = []
        if before.imitation.trainable != self.config.imitation.trainable:
            changes.append(f'imitation.trainable {list(before.imitation.trainable) or "all"} '
                           f'-> {list(self.config.imitation.trainable) or "all"}')
        if new_inputs:
            changes.append('new model inputs')
        if changes:
            # Adam's moments belong to the parameters they were kept for: another list of
            # them (more weights trained, new input rows) starts them afresh
            print(f'imitate: {"; ".join(changes)}: the optimizer starts afresh (the weights, '
                  'the aggregate and the schedule go on)', file=sys.stderr)
        else:
            self.optimizer.load_state_dict(state['optimizer'])
        self.state = ImitationState.restored(state['counters'])
        self.rng.bit_generator.state = state['rng']
        self.teacher.rng.bit_generator.state = state['teacher_rng']
        self.generator.set_state(state['generator'])
        if len(state['game_rngs']) != len(self.games) or any(
                len(saved) != len(game.rngs)
                for saved, (game, _) in zip(state['game_rngs'], self.games)):
            raise CheckpointError(f'checkpoint {path!r} was trained with other team sizes or '
                                  'environment counts')
        for saved, episode, (game, _) in zip(state['game_rngs'], state['game_episodes'],
                                             self.games):
            for r, s in zip(game.rngs, saved):
                r.bit_generator.state = s
            game.episode = episode
        tables = state.get('plane_tables') or [[state['dc_table'], state['adc_table']]]
        if len(tables) != len(self.slots):
            raise CheckpointError(f'checkpoint {path!r} was trained on {len(tables)} maps, '
                                  f'this config plays {len(self.slots)}')
        for slot, (dc_state, adc_state) in zip(self.slots, tables):
            slot.dc_table.load_state_dict(dc_state)
            slot.adc_table.load_state_dict(adc_state)
        torch.set_rng_state(state['torch_rng'])
        dataset_path = os.path.join(take_up_run(path, self.run_dir), 'dataset.pt')
        saved = torch.load(dataset_path, weights_only=True) \
            if os.path.exists(dataset_path) else None
        if saved is not None and saved['round'] == self.state.round:
            for slot, dataset in zip(self.slots, saved.get('datasets') or [saved['dataset']]):
                slot.dataset.load_state_dict(dataset)
        else:
            print(f'warning: no dataset saved at round {self.state.round} next to {path}; '
                  'resuming with an empty aggregate (not an exact resume)', file=sys.stderr)
        trim_progress(self.run_dir, self.state.round, CSV_FIELDS)


def trainable_parameters(net, prefixes: tuple) -> list:
    """The parameters of `net` whose names start with one of `prefixes` (imitation.trainable;
    () = all); the others stop taking gradients. CheckpointError for a prefix that names
    none (a typo would otherwise freeze the whole network)."""
    named = list(net.named_parameters())
    if not prefixes:
        return [p for _, p in named]
    for prefix in prefixes:
        if not any(name.startswith(prefix) for name, _ in named):
            raise CheckpointError(f'imitation.trainable {prefix!r} names no parameter of this '
                                  'network (its parameters start with: '
                                  f"{sorted({n.split('.')[0] for n, _ in named})})")
    chosen = []
    for name, param in named:
        param.requires_grad_(any(name.startswith(prefix) for prefix in prefixes))
        if param.requires_grad:
            chosen.append(param)
    return chosen


def main(argv=None) -> int:
    return trainer_main(
        parse_args(argv, prog='imitate', description=__doc__.split('\n')[0]), 'imitate',
        ImitationTrainer, lambda s: f"round {s['rounds']}",
        lambda s: f"{s['rounds']} rounds, {s['episodes']} episodes, {s['samples']} labelled "
                  f"agent-states in {s['wall_s']:.0f} s ({s['cpu_s']:.0f} CPU s); "
                  f"last reward/episode {s['last_reward_mean']}")


if __name__ == '__main__':
    sys.exit(main())
