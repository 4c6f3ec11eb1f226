# The users' policy trained by a privileged teacher (beyond the paper; `imitate`,
# docs/TRAINING.md): the sfDA7 network with the paper's observation and architecture learns
# the full-state adc_greedy's moves on its own states (DAgger), on rich DCs. One network shared
# by all agents on the N-independent local view (self, others, walls, objects), so it drives
# any team size; teams of 2, 3, 4 and 6 are played every round.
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
  lr: 0.001
train:
  n_envs: 16
  seed: 0
  threads: 1
  dc_sampler: rich
  checkpoint_every: 64
  keep_checkpoints: 3
  run_dir: runs
imitation:
  teacher: adc_greedy
  rounds: 150
  beta_start: 1.0
  beta_decay: 0.9
  beta_end: 0.0
  dataset_capacity: 1000000
  updates_per_round: 200
  batch_size: 256
  loss: ce
  margin: 0.8
  loop_guard: true
  team_sizes: [4]
