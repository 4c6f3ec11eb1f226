# The users' policy trained by a privileged teacher (beyond the paper; `imitate`,
# docs/TRAINING.md): the sfDA7 network with the paper's observation, learns the full-state
# adc_greedy's moves on its own states (DAgger), on rich DCs. Two named departures from the
# paper's architecture: a seen memory (model.memory: one more conditional stream over where the
# agent looked when) and local planes (the 7 x 7 windows of its DC, ADC and memory join its
# local view). One network shared by all agents on the N-independent local view (self, others,
# walls, objects), so it drives any team size. `--set model.memory= --set
# model.local_planes=false` trains the paper's network instead.
game:
  map: central_room
  n_agents: 4
  n_objects: 80
  episode_steps: 200
  agent_channels: self_others
model:
  kind: sfda7
  memory: seen
  memory_decay: 0.98
  local_planes: true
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
  dataset_capacity: 600000
  updates_per_round: 200
  batch_size: 256
  loss: ce
  margin: 0.8
  loop_guard: true
  team_sizes: [4]
