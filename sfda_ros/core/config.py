"""Configuration: frozen dataclasses loaded from YAML, every field documented once, here.

A config file has up to five sections, `game`, `model`, `learner`, `train`, `imitation`; each
maps onto the dataclass of the same name. Unknown keys, wrong types and out-of-range values raise
`ConfigError` naming the offending key and value. Defaults follow the paper (Table I) and the
public baseline code (docs/TRAINING.md compares them); the comment on each field says which.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
import math
import os
import typing
from typing import Any, Mapping

import yaml


class ConfigError(ValueError):
    """A configuration file or override is malformed."""


@dataclass(frozen=True)
class GameConfig:
    """The object collection game (paper §III-B, §V-A)."""

    map: str = 'central_room'
    """Map name in config/maps/ (without .yaml) or a path to a map YAML file (ASCII rows, or a
    nav2 map_server YAML with a PGM / PNG image)."""
    cell_size: float = 0.0
    """map_server maps: metres per game cell (0: one cell per image pixel). ASCII maps: 0."""
    n_agents: int = 4
    """N, number of agents (paper: 4)."""
    n_objects: int = 80
    """Objects kept in the world; a collected one respawns at once (paper/baseline: 80)."""
    object_density: float = 0.0
    """Beyond the paper: > 0 keeps round(object_density x object cells) objects instead of
    n_objects, the same density on maps of any size (the paper's map: 80 / 1000 = 0.08)."""
    episode_steps: int = 200
    """H, steps per episode (paper: 200)."""
    view_size: int = 7
    """R_X = R_Y, side of the square local view centred on the agent (paper: 7)."""
    reward_object: float = 1.0
    """r_o, for collecting an object inside the agent's own DC (outside it earns 0)."""
    reward_collision: float = -1.0
    """r_c, for bumping into a wall or another agent (the move does not happen)."""
    reward_move: float = 0.0
    """r_m, for every other step (baseline: 0)."""
    agent_channels: str = 'per_agent'
    """'per_agent': the paper's N + 2 local channels (self first, then others by index);
    'self_others': 4 channels (self, all others, walls, objects), independent of N."""


@dataclass(frozen=True)
class ModelConfig:
    """sfDA6-X / sfDA7-X network (paper §III-D, §IV; sizes from the baseline code)."""

    kind: str = 'sfda7'
    """'sfda6' (conditional planes: positional matrix, DC) or 'sfda7' (+ ADC)."""
    embed_dim: int = 64
    """C_L, width of the local encoder; the conditional streams split it (64 / #streams)."""
    n_heads: int = 4
    """Attention heads in every transformer block (baseline: 4)."""
    cond_layers: int = 1
    """L_m, transformer blocks per conditional stream (baseline: 1)."""
    local_layers: int = 1
    """L_L, transformer blocks of the local encoder (baseline: 1)."""
    mlp_ratio: int = 4
    """Hidden width of a block's MLP, as a multiple of its width (baseline: 4)."""
    cond_patch: int = 5
    """P_m, patch side of the conditional planes; planes are zero-padded to a multiple."""
    cond_dim: int = 0
    """C_m, width of every conditional stream; 0 means embed_dim // #streams rounded down to a
    multiple of n_heads (baseline: 64 / 2 = 32 for sfda6; sfda7: 64 / 3 -> 20)."""
    local_patch: int = 1
    """P_L, patch side of the local view (baseline: 1 -> 49 tokens for 7 x 7)."""
    n_cosines: int = 4
    """Cosine basis functions embedding tau in the IQN head (baseline: 4; IQN paper: 64)."""
    dueling_hidden: int = 128
    """Hidden width of the dueling value / advantage MLPs (baseline: [128])."""
    adc_scale: float = 0.0
    """ADC planes are divided by this before entering the network; 0 means N - 1."""
    memory: str = ''
    """Beyond the paper: '' (none, the paper) or 'seen', one more conditional stream over the
    agent's seen memory (core.observation.SeenMemory: decay ** steps since each cell was last
    in its view), the memory a memoryless network lacks for exploring its area. 'team': the
    same stream over the team's seen memory (a cell also counts as seen when it was in a
    teammate's view where the agent's ADC is above 0, as local_adc_team_scout keeps it; it
    needs every agent's position each decision). 'seen' and 'team' share their weights.
    'both': the 'seen' stream and, beside it, a 'team' stream over the team's memory (the
    memory planes are (..., 2, X, Y): own, team); a 'seen' checkpoint starts it with the team
    stream's phi rows at zero, so it first plays as the 'seen' network does."""
    local_planes: bool = False
    """Beyond the paper: the 7 x 7 windows of the DC, the ADC (and the seen memory) around the
    agent join its local view as channels, so the local encoder sees which cells in view are
    in its DC. Computed inside the network from the planes and the position it already gets:
    the observation is the paper's."""
    memory_decay: float = 0.98
    """Per-step decay of the seen memory (0.98: a cell seen 34 steps ago reads 0.5)."""
    working_grid: tuple = ()
    """Beyond the paper: () builds the conditional streams for the training map's grid (the
    paper; the checkpoint then plays that map only). [W_X, W_Y] makes the network
    map-independent: the conditional planes of any map are resampled to W_X x W_Y cells (area
    average) and the agent's cell to the working cell holding its centre, while the local view
    and the local planes stay at the map's own cells (docs/TRAINING.md)."""
    map_stream: bool = False
    """Beyond the paper: one more conditional stream over the map's walls (1 wall, 0 free),
    so a network that plays many maps sees the one it is on."""
    context_scales: tuple = ()
    """Beyond the paper: () none; [k, ...] (odd integers >= 3) gives the local encoder, for
    each k, the (k R) x (k R) cells around the agent pooled to R x R blocks of k x k cells,
    three channels a scale: the share of floor, of floor still to explore in the agent's DC,
    and of floor still to explore in the open area (where the ADC is at its lowest), to
    explore meaning 1 - the memory plane (the team's memory for 'both'). What the scripted
    scouts steer by, at the scale of a room rather than of one view. Needs model.memory,
    model.map_stream and sfda7; a checkpoint without it starts one with the new channels'
    weights at zero (SfdaNet.context_windows)."""
    frontier_paths: bool = False
    """Beyond the paper: with model.context_scales, two more local channels: for each cell of
    the R x R view, how near by a path over the floor (4-neighbourhood, inside the widest
    context window) the nearest cell to explore (the memory plane below 0.5: not in view for
    about 34 steps or never) lies, in the agent's DC and in the open area: 1 - d / (D + 1)
    for d <= D steps, 0 beyond or where no path leads, D the widest window's margin
    ((k R - R) / 2). Where the pooled context says how much is left around the agent, this
    says which way through the walls it lies (SfdaNet.frontier_paths); a checkpoint without
    it starts one with the new channels' weights at zero."""
    path_gradients: bool = False
    """Beyond the paper: with model.context_scales, two more local channels that reach the
    whole floor, not only the widest window: for each cell c of the R x R view, with d the
    path length over the map's floor from a cell to the nearest cell to explore (as for
    model.frontier_paths; in the DC and in the open area), (d(agent) - d(c)) / r clipped to
    [-1, 1] (r = (R - 1) / 2; 1: r steps nearer than the agent's cell), -1 on walls, off the
    map and where no path leads, 0 everywhere when no cell to explore can be reached.
    frontier_paths reads 0 beyond its D steps, on a third of the decisions on a large map
    (docs/NOTES.md, stop 40); this says which way to go from anywhere (core.model.
    path_gradient). A checkpoint without it starts one with the new channels' weights at
    zero."""
    object_paths: bool = False
    """Beyond the paper: with model.context_scales, two more local channels toward the objects
    the agent sees: the path gradients of model.path_gradients with the objects of the local
    view as targets (those in the DC, those in the open area) and the other agents in view as
    obstacles, as the scripted scouts steer in view (core.model.path_gradient). The student
    lost about half of its gap to the scout where an object is in view (docs/NOTES.md, stops
    35 and 41). A checkpoint without it starts one with the new channels' weights at zero."""


@dataclass(frozen=True)
class LearnerConfig:
    """IQN learner (paper Table I; baseline code for what the paper leaves open)."""

    lr: float = 1e-3
    """Adam learning rate (paper: 1e-3)."""
    adam_eps: float = 1e-8
    """Adam epsilon (paper: 1e-8)."""
    gamma: float = 0.9
    """Discount factor (paper: 0.9)."""
    batch_size: int = 32
    """Transitions per gradient step (paper: 32)."""
    n_quantiles: int = 4
    """N, tau samples for the online network in the loss (baseline: 4)."""
    n_target_quantiles: int = 4
    """N', tau samples for the target network in the loss (baseline: 4)."""
    n_action_quantiles: int = 4
    """K, tau samples when acting (baseline: 4)."""
    kappa: float = 1.0
    """Huber threshold of the quantile loss (IQN: 1)."""
    double_dqn: bool = True
    """Pick the next action with the online network, evaluate it with the target (baseline)."""
    eps_start: float = 1.0
    """Initial epsilon of epsilon-greedy (paper: 1.0)."""
    eps_end: float = 0.05
    """Epsilon floor (paper: 0.05)."""
    eps_decay: float = 0.998
    """Epsilon multiplied by this after every episode (paper/baseline: 0.998)."""
    target_sync_episodes: int = 1
    """Hard copy online -> target every this many episodes (baseline: 1)."""
    grad_clip: float = 0.1
    """Gradient-norm clip (baseline: 0.1)."""
    replay_capacity: int = 100_000
    """Replay transitions kept per learner (baseline: 100,000)."""
    warmup_steps: int = 1_000
    """Environment steps before the first update (baseline: 1,000)."""
    updates_per_step: float = 1.0
    """Gradient steps per vectorized environment step (baseline: 1 per env step)."""
    shared_params: bool = False
    """False: one network per agent, as in the paper; True: one network fed by all agents."""


@dataclass(frozen=True)
class TrainConfig:
    """Training run (paper §V-A)."""

    episodes: int = 20_000
    """Episodes in total, over all n_envs environments (paper: 20,000 = 4 M steps at
    H = 200); the trainer runs ceil(episodes / n_envs) rounds of n_envs parallel episodes."""
    n_envs: int = 1
    """B, vectorized environments stepped together (paper: 1)."""
    seed: int = 0
    """Seeds game, exploration, replay sampling and network initialisation."""
    device: str = 'cpu'
    """Torch device for learning and batched inference ('cpu' or 'cuda')."""
    threads: int = 0
    """torch.set_num_threads; 0 leaves torch's default."""
    dc_set: tuple = ('entire', 'half0', 'half1', 'half2', 'half3')
    """Training DC set; each agent draws one at random per episode (paper Fig. 8)."""
    dc_sampler: str = 'uniform'
    """How DCs are drawn per episode: 'uniform' (the paper: each agent one of dc_set) or
    'rich' (beyond the paper: halves, quadrants, rectangles, unions, and team patterns where
    some agents share or split an area and the others are free; core/dc_sampler.py)."""
    dc_open_share: float = 0.0
    """With dc_sampler 'rich': the share of episodes in which every agent's DC is 'entire'
    (nobody instructed; the mixture alone draws it in 0.04 % of 4-agent episodes)."""
    init_from: str = ''
    """Warm start: a checkpoint whose online weights initialise the online and target
    networks (same model and team size); '' trains from scratch. Ignored on --resume."""
    checkpoint_every: int = 100
    """Write a checkpoint every this many episodes."""
    keep_checkpoints: int = 3
    """Periodic checkpoints kept (plus best.pt and last.pt)."""
    log_every: int = 1
    """Log a CSV / TensorBoard row every this many episodes."""
    run_dir: str = 'runs'
    """Parent folder of run directories."""
    matmul_precision: str = 'float32'
    """Matmul operands of training and acting: 'float32' (exact) or 'bfloat16' (CPU AMX /
    GPU tensor cores; parameters, losses and every other op stay float32)."""
    save_replay: bool = True
    """Write the replay buffer next to each checkpoint (replay.pt) so a resume is exact."""


MEMORIES = ('', 'seen', 'team', 'both')
"""model.memory's choices."""
TEACHERS = ('greedy', 'adc_greedy', 'hybrid_greedy', 'hybrid_adc_greedy', 'hybrid_scout',
            'hybrid_adc_scout', 'local_scout', 'local_adc_scout', 'local_adc_team_scout')
"""imitation.teacher's choices (core/imitation.py says what each labels)."""


@dataclass(frozen=True)
class ImitationConfig:
    """Privileged-teacher training (`imitate`; beyond the paper, docs/TRAINING.md): DAgger
    from a full-state scripted teacher. Ignored by `train` and by the faithful configs."""

    teacher: str = 'adc_greedy'
    """What labels every state the student visits (TEACHERS): a full-state script, a hybrid_*
    one that explores as a local script where no object of the area is in view, or a local
    script (the student's own information and memory)."""
    rounds: int = 200
    """DAgger rounds; each plays train.n_envs episodes, then trains on the aggregate."""
    beta_start: float = 1.0
    """Probability that the teacher, not the student, picks an agent's move in round 0."""
    beta_decay: float = 0.8
    """beta is multiplied by this after every round (teacher -> student)."""
    beta_end: float = 0.0
    """beta's floor (0: the student alone acts at the end, as in DAgger)."""
    dataset_capacity: int = 1_000_000
    """Labelled agent-states kept (a ring: the oldest go first)."""
    updates_per_round: int = 200
    """Gradient steps after every round."""
    batch_size: int = 256
    """Labelled agent-states per gradient step."""
    lr_end: float = 0.0
    """The learning rate falls linearly from learner.lr at round 0 to this at the last round
    (imitation.rounds); 0 keeps learner.lr throughout."""
    batch_group: int = 8
    """Samples per batch that share one agent-episode's DC and ADC (core.imitation
    LabelledStates.sample): fewer planes to encode per batch; 1 draws every sample alone."""
    loss: str = 'ce'
    """'ce' (cross-entropy, the mean quantiles as logits) or 'margin' (DQfD's large-margin
    loss: a best teacher action must lead the others by `margin`). Either accepts every action
    the teacher rates best (ties are common on a grid). In a probe (300 steps of 256 on the
    first rounds' data) ce reached 75 % agreement, margin 40-60 %."""
    margin: float = 0.8
    """Margin of the 'margin' loss (DQfD: 0.8)."""
    compliant_labels: bool = False
    """Label an object rule (core.imitation.compliant_costs): an instructed agent walks around
    an object outside its DC where there is room, instead of taking it on its way. Stricter
    than the DC guard's (core.guards), which never detours: the student learns to stay off
    other DCs' objects itself (the network alone's compliance). False labels the teacher's
    moves as they are."""
    td_weight: float = 0.0
    """Reward fine-tuning beside the labels (DQfD, Hester et al. 2018; beyond the paper): the
    weight of IQN's n-step quantile Huber loss on the game's reward (learner.gamma, kappa,
    n_target_quantiles, double_dqn), against a target network synced at every round's start.
    The aggregate then keeps every agent-state with its move, reward and successor, labelled
    or not. 0: the labels alone (the dataset as before)."""
    td_steps: int = 3
    """n of the n-step return of the TD loss; it is cut at the episode's end, where it
    bootstraps (a time limit, as in `train`)."""
    bc_weight: float = 1.0
    """Weight of the imitation loss (imitation.loss); with td_weight > 0, 0 trains on the
    reward alone."""
    td_temperature: float = 0.05
    """With td_weight > 0 the imitation loss reads the quantile means divided by this, so that
    the gaps it asks between moves are of the size of the TD targets' advantages. When reward
    fine-tuning starts, the head's advantages are scaled by it and its value is shifted to the
    level of the returns (mean reward / (1 - gamma)); both leave the policy and the imitation
    loss exactly as they were (a label-trained head's values sit at an arbitrary level)."""
    loop_guard: bool = True
    """The student acts with the loop guard (core/loops.py), as the policy node runs it, so
    the teacher labels the states the deployed policy visits."""
    team_sizes: tuple = ()
    """Team sizes played every round (N-independent students); () means (game.n_agents,)."""
    maps: tuple = ()
    """Maps played every round (names or paths, as game.map); () means (game.map,). More than
    one map needs a map-independent student (model.working_grid)."""
    procedural_maps: int = 0
    """Also play the procedural maps procedural/0 ... procedural/<this - 1> (core/procedural.py;
    seeds from 1000 on are held out for evaluation)."""
    trainable: tuple = ()
    """Parameter-name prefixes of the weights the updates change (e.g. ['streams.team',
    'phi']: a new stream and its mixing layer, the rest frozen as started); () trains every
    weight. Each prefix must name at least one parameter."""


@dataclass(frozen=True)
class Config:
    """Everything a run needs; what a checkpoint stores so a node can rebuild the model."""

    game: GameConfig = field(default_factory=GameConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    imitation: ImitationConfig = field(default_factory=ImitationConfig)

    def validate(self) -> 'Config':
        """Raise ConfigError on a value outside its range; return self."""
        g, m, lr, t, im = self.game, self.model, self.learner, self.train, self.imitation
        checks = [
            (g.n_agents >= 1, 'game.n_agents', g.n_agents, '>= 1'),
            (g.n_objects >= 0, 'game.n_objects', g.n_objects, '>= 0'),
            (0 <= g.object_density < 1, 'game.object_density', g.object_density, 'in [0, 1)'),
            (g.cell_size >= 0 and g.cell_size != float('inf'), 'game.cell_size', g.cell_size,
             'a finite number of metres >= 0'),
            (g.episode_steps >= 1, 'game.episode_steps', g.episode_steps, '>= 1'),
            (g.view_size >= 3 and g.view_size % 2 == 1, 'game.view_size', g.view_size,
             'an odd integer >= 3'),
            (g.agent_channels in ('per_agent', 'self_others'), 'game.agent_channels',
             g.agent_channels, "'per_agent' or 'self_others'"),
            (m.kind in ('sfda6', 'sfda7'), 'model.kind', m.kind, "'sfda6' or 'sfda7'"),
            (m.embed_dim > 0 and m.embed_dim % m.n_heads == 0, 'model.embed_dim', m.embed_dim,
             'a positive multiple of model.n_heads'),
            (m.cond_patch >= 1, 'model.cond_patch', m.cond_patch, '>= 1'),
            (m.local_patch >= 1 and g.view_size % m.local_patch == 0, 'model.local_patch',
             m.local_patch, 'a divisor of game.view_size'),
            (m.n_cosines >= 1, 'model.n_cosines', m.n_cosines, '>= 1'),
            (m.adc_scale >= 0, 'model.adc_scale', m.adc_scale, '>= 0'),
            (m.memory in MEMORIES, 'model.memory', m.memory, "'', 'seen', 'team' or 'both'"),
            (m.memory not in ('team', 'both') or m.kind == 'sfda7', 'model.memory', m.memory,
             "'' or 'seen' for sfda6 (the team's memory reads the ADC)"),
            (0 < m.memory_decay < 1, 'model.memory_decay', m.memory_decay, 'in (0, 1)'),
            (m.working_grid == () or (len(m.working_grid) == 2 and all(
                isinstance(v, int) and v >= m.cond_patch for v in m.working_grid)),
             'model.working_grid', m.working_grid,
             '[] or [W_X, W_Y], integers of at least model.cond_patch'),
            (all(isinstance(k, int) and k >= 3 and k % 2 == 1 for k in m.context_scales)
             and len(set(m.context_scales)) == len(m.context_scales), 'model.context_scales',
             m.context_scales, '[] or distinct odd integers >= 3'),
            (not m.context_scales or (m.memory and m.map_stream and m.kind == 'sfda7'),
             'model.context_scales', m.context_scales,
             '[] unless model.memory and model.map_stream are set and model.kind is sfda7'),
            (not m.frontier_paths or bool(m.context_scales), 'model.frontier_paths',
             m.frontier_paths, 'false unless model.context_scales is set'),
            (not m.path_gradients or bool(m.context_scales), 'model.path_gradients',
             m.path_gradients, 'false unless model.context_scales is set'),
            (not m.object_paths or bool(m.context_scales), 'model.object_paths',
             m.object_paths, 'false unless model.context_scales is set'),
            (lr.lr > 0, 'learner.lr', lr.lr, '> 0'),
            (0 <= lr.gamma < 1, 'learner.gamma', lr.gamma, 'in [0, 1)'),
            (lr.batch_size >= 1, 'learner.batch_size', lr.batch_size, '>= 1'),
            (min(lr.n_quantiles, lr.n_target_quantiles, lr.n_action_quantiles) >= 1,
             'learner.n_*quantiles', (lr.n_quantiles, lr.n_target_quantiles,
                                      lr.n_action_quantiles), '>= 1'),
            (lr.kappa > 0, 'learner.kappa', lr.kappa, '> 0'),
            (0 <= lr.eps_end <= lr.eps_start <= 1, 'learner.eps_start/eps_end',
             (lr.eps_start, lr.eps_end), '0 <= eps_end <= eps_start <= 1'),
            (0 < lr.eps_decay <= 1, 'learner.eps_decay', lr.eps_decay, 'in (0, 1]'),
            (lr.target_sync_episodes >= 1, 'learner.target_sync_episodes',
             lr.target_sync_episodes, '>= 1'),
            (lr.replay_capacity >= lr.batch_size, 'learner.replay_capacity',
             lr.replay_capacity, '>= learner.batch_size'),
            (lr.updates_per_step >= 0, 'learner.updates_per_step', lr.updates_per_step, '>= 0'),
            (t.episodes >= 1, 'train.episodes', t.episodes, '>= 1'),
            (t.n_envs >= 1, 'train.n_envs', t.n_envs, '>= 1'),
            (len(t.dc_set) >= 1, 'train.dc_set', t.dc_set, 'a non-empty list of DC names'),
            (t.dc_sampler in ('uniform', 'rich'), 'train.dc_sampler', t.dc_sampler,
             "'uniform' or 'rich'"),
            (0.0 <= t.dc_open_share <= 1.0, 'train.dc_open_share', t.dc_open_share,
             'a share in [0, 1]'),
            (t.checkpoint_every >= 1, 'train.checkpoint_every', t.checkpoint_every, '>= 1'),
            (t.matmul_precision in ('float32', 'bfloat16'), 'train.matmul_precision',
             t.matmul_precision, "'float32' or 'bfloat16'"),
            (im.teacher in TEACHERS, 'imitation.teacher', im.teacher,
             f'one of {list(TEACHERS)}'),
            (im.rounds >= 1, 'imitation.rounds', im.rounds, '>= 1'),
            (0 <= im.beta_end <= im.beta_start <= 1, 'imitation.beta_start/beta_end',
             (im.beta_start, im.beta_end), '0 <= beta_end <= beta_start <= 1'),
            (0 < im.beta_decay <= 1, 'imitation.beta_decay', im.beta_decay, 'in (0, 1]'),
            (im.dataset_capacity >= im.batch_size >= 1, 'imitation.dataset_capacity',
             (im.dataset_capacity, im.batch_size), 'dataset_capacity >= batch_size >= 1'),
            (im.updates_per_round >= 0, 'imitation.updates_per_round', im.updates_per_round,
             '>= 0'),
            (im.batch_group >= 1, 'imitation.batch_group', im.batch_group, '>= 1'),
            (0 <= im.procedural_maps <= 1000, 'imitation.procedural_maps', im.procedural_maps,
             'in [0, 1000] (seeds from 1000 on are held out)'),
            (len(im.maps) + im.procedural_maps <= 1 or bool(m.working_grid), 'imitation.maps',
             im.maps, 'one map unless model.working_grid makes the student map-independent'),
            (im.lr_end >= 0, 'imitation.lr_end', im.lr_end, '>= 0'),
            (all(isinstance(p, str) and p for p in im.trainable), 'imitation.trainable',
             im.trainable, 'a list of parameter-name prefixes'),
            (im.loss in ('margin', 'ce'), 'imitation.loss', im.loss, "'margin' or 'ce'"),
            (im.margin > 0, 'imitation.margin', im.margin, '> 0'),
            (im.td_weight >= 0 and im.bc_weight >= 0 and im.td_weight + im.bc_weight > 0,
             'imitation.td_weight/bc_weight', (im.td_weight, im.bc_weight),
             'weights >= 0, not both 0'),
            (im.td_steps >= 1, 'imitation.td_steps', im.td_steps, '>= 1'),
            (im.td_temperature > 0, 'imitation.td_temperature', im.td_temperature, '> 0'),
            (all(isinstance(n, int) and not isinstance(n, bool) and n >= 1
                 for n in im.team_sizes), 'imitation.team_sizes', im.team_sizes,
             'a list of team sizes >= 1'),
            (not im.team_sizes or set(im.team_sizes) == {g.n_agents}
             or g.agent_channels == 'self_others', 'imitation.team_sizes', im.team_sizes,
             "one size, game.n_agents, unless game.agent_channels is 'self_others'"),
        ]
        for ok, key, value, expected in checks:
            if not ok:
                raise ConfigError(f'{key} = {value!r}: expected {expected}')
        return self

    def to_dict(self) -> dict:
        """Plain nested dict (YAML / checkpoint friendly; tuples become lists)."""
        def plain(value):
            if isinstance(value, tuple):
                return [plain(v) for v in value]
            return value
        return {section.name: {f.name: plain(getattr(getattr(self, section.name), f.name))
                               for f in fields(getattr(self, section.name))}
                for section in fields(self)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> 'Config':
        """Build and validate a Config from a nested mapping; missing keys take defaults."""
        data = {} if data is None else data
        if not isinstance(data, Mapping):
            raise ConfigError(f'config must be a mapping of sections, got {type(data).__name__}')
        section_types = {f.name: _section_type(f) for f in fields(cls)}
        unknown = set(data) - set(section_types)
        if unknown:
            raise ConfigError(f'unknown config section(s) {sorted(unknown)}; '
                              f'expected some of {sorted(section_types)}')
        sections = {}
        for name, section_cls in section_types.items():
            sections[name] = _build_section(section_cls, name, data.get(name) or {})
        return cls(**sections).validate()

    def with_overrides(self, overrides: list[str] | tuple[str, ...]) -> 'Config':
        """Apply `section.key=value` strings (value parsed as YAML), e.g. 'train.seed=3'."""
        data = self.to_dict()
        for item in overrides:
            key, sep, raw = item.partition('=')
            section, dot, name = key.strip().partition('.')
            if not sep or not dot:
                raise ConfigError(f'override {item!r}: expected section.key=value')
            if section not in data or name not in data[section]:
                raise ConfigError(f'override {item!r}: unknown key {key.strip()!r}')
            if not raw.strip():          # `--set train.init_from=`: the empty string
                data[section][name] = ''
                continue
            try:
                data[section][name] = yaml.safe_load(raw)
            except yaml.YAMLError as exc:
                raise ConfigError(f'override {item!r}: value is not valid YAML ({exc})') from exc
        return Config.from_dict(data)


def _section_type(f: dataclasses.Field) -> type:
    return f.default_factory().__class__  # type: ignore[misc]


def _build_section(section_cls: type, section: str, values: Any):
    if not isinstance(values, Mapping):
        raise ConfigError(f'section {section!r} must be a mapping, got {values!r}')
    hints = typing.get_type_hints(section_cls)
    known = {f.name for f in fields(section_cls)}
    unknown = set(values) - known
    if unknown:
        raise ConfigError(f'unknown key(s) {sorted(unknown)} in section {section!r}; '
                          f'known keys: {sorted(known)}')
    kwargs = {}
    for name, value in values.items():
        kwargs[name] = _coerce(f'{section}.{name}', hints[name], value)
    return section_cls(**kwargs)


INT64 = (-2 ** 63, 2 ** 63 - 1)


def coerce_scalar(key: str, kind: type, value: Any, error: type[Exception] = ConfigError):
    """`value` as a bool / int / float / str, the one rule of config files and ROS parameters.

    What a user obviously meant is accepted: an integer for a float (`lr: 1`), a whole float
    for an integer (`seed: 2.0`), a number for a string (`case:=999`). Floats must be finite,
    integers fit 64 bits; nothing else converts (`n_agents: four`, `seed: 1.5`, `true` for a
    number). Raises `error` naming `key` otherwise.
    """
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is bool:
        if isinstance(value, bool):
            return value
        raise error(f'{key} = {value!r}: expected true or false')
    if kind is int:
        if isinstance(value, float) and math.isfinite(value) and value.is_integer():
            value = int(value)
        if isinstance(value, int) and not isinstance(value, bool) and \
                INT64[0] <= value <= INT64[1]:
            return value
        raise error(f'{key} = {value!r}: expected an integer')
    if kind is float:
        if number and math.isfinite(float(value)):
            return float(value)
        raise error(f'{key} = {value!r}: expected a finite number')
    if kind is str:
        if isinstance(value, str):
            return value
        if number:
            return str(value)
        raise error(f'{key} = {value!r}: expected a string')
    raise TypeError(f'{key}: no rule for {kind.__name__}')


def _coerce(key: str, hint: type, value: Any):
    """Check `value` against the field type (coerce_scalar; lists for tuples)."""
    if hint in (bool, int, float, str):
        return coerce_scalar(key, hint, value)
    if hint is tuple:
        if isinstance(value, str) or not isinstance(value, (list, tuple)):
            raise ConfigError(f'{key} = {value!r}: expected a list')
        return tuple(value)
    return value


def load_config(path: str | os.PathLike, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Read a YAML config file (sections game/model/learner/train) and apply overrides."""
    try:
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
    except FileNotFoundError as exc:
        raise ConfigError(f'config file {os.fspath(path)!r} does not exist') from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f'config file {os.fspath(path)!r} is not valid YAML: {exc}') from exc
    try:
        config = Config.from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f'{os.fspath(path)}: {exc}') from exc
    return config.with_overrides(overrides) if overrides else config


def save_config(config: Config, path: str | os.PathLike) -> None:
    """Write the resolved config as YAML."""
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(config.to_dict(), stream, sort_keys=False)
