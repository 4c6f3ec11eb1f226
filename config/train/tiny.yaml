# Tiny smoke / test config: the 9 x 7 'tiny' map, short episodes, a small network.
# Not a paper setting; every section follows sfda_ros/core/config.py.
game:
  map: tiny
  n_agents: 4
  n_objects: 8
  episode_steps: 40
model:
  kind: sfda7
  embed_dim: 16
  n_heads: 2
  cond_patch: 3
  dueling_hidden: 32
learner:
  batch_size: 32
  replay_capacity: 5000
  warmup_steps: 200
  eps_decay: 0.98
  updates_per_step: 1.0
train:
  episodes: 40
  n_envs: 4
  seed: 0
  threads: 1
  checkpoint_every: 20
  keep_checkpoints: 2
  run_dir: runs
