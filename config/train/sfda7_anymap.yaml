# The map-independent users' policy (beyond the paper; `imitate`, docs/TRAINING.md): the
# privileged-teacher student of sfda7_teacher.yaml made to play any map. Its conditional planes
# are resampled to a 50 x 25 working grid (model.working_grid) and a map stream reads the walls
# (model.map_stream); the local view and local planes stay at the map's own cells. It learns on
# the paper's map and procedural facility maps (rooms, corridors, aisles, halls, 20 x 12 to
# 100 x 60 cells; core/procedural.py) at the paper's object density, team sizes 3, 4 and 6,
# warm-started from models/sfda7_teacher.pt (which has the same streams and token counts).
game:
  map: central_room
  n_agents: 4
  object_density: 0.08
  episode_steps: 200
  agent_channels: self_others
model:
  kind: sfda7
  memory: seen
  memory_decay: 0.98
  local_planes: true
  working_grid: [50, 25]
  map_stream: true
  cond_dim: 16
learner:
  shared_params: true
  lr: 0.0005
train:
  n_envs: 16
  seed: 0
  threads: 1
  dc_sampler: rich
  checkpoint_every: 64
  keep_checkpoints: 3
  run_dir: runs
  # the users' policy; the shipped sfda7_anymap.pt started from its round 88 (docs/REPRODUCTION.md
  # §10: git show 622823d:models/sfda7_teacher.pt), the file is round 28 of §10c since 2026-12-22
  init_from: models/sfda7_teacher.pt
imitation:
  teacher: adc_greedy
  rounds: 120
  beta_start: 0.5
  beta_decay: 0.95
  beta_end: 0.0
  dataset_capacity: 600000
  updates_per_round: 200
  batch_size: 256
  loss: ce
  margin: 0.8
  loop_guard: true
  team_sizes: [4, 3, 6]
  maps: [central_room]
  procedural_maps: 15
