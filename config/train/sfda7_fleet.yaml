# The fleet policy (beyond the paper): the users' policy made independent of the team size.
# One network shared by all agents (learner.shared_params) on the N-independent local view
# (game.agent_channels: self_others = self, all others, walls, objects), so one checkpoint
# drives teams of 2, 3, 4, 6, ... agents; the ADC is fed as the fraction of the other agents
# that cover a cell (ADC / (N - 1)), which is N-independent too. Trained on the rich DCs of
# sfda7_rich.yaml, warm-started from the users' policy (learner 0's network, adapted by
# core.model.adapt_weights), at replay ratio 0.35 with 64 environments (the setting that
# won the equal-CPU comparison in docs/REPRODUCTION.md).
game:
  map: central_room
  n_agents: 4
  n_objects: 80
  episode_steps: 200
  agent_channels: self_others
model:
  kind: sfda7
learner:
  shared_params: true
  batch_size: 32
  updates_per_step: 0.7
  eps_start: 0.05
train:
  episodes: 20000
  n_envs: 64
  seed: 0
  threads: 1
  dc_sampler: rich
  init_from: models/sfda7_rich.pt
  checkpoint_every: 64
  keep_checkpoints: 3
  run_dir: runs
