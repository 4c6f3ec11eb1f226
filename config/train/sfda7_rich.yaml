# The users' policy (beyond the paper): sfDA7-IQN trained on a rich DC distribution (halves,
# quadrants, random rectangles and unions of two, and team patterns where some agents share
# or split an area and the others are free; sfda_ros/core/dc_sampler.py), so that it obeys
# the DCs users publish and its uninstructed agents fill what the others leave open.
# Warm-started from the faithful sfDA7 policy (models/sfda7_iqn.pt), so exploration starts
# low. Everything else is sfda7_iqn.yaml (the paper's learner at replay ratio 2).
game:
  map: central_room
  n_agents: 4
  n_objects: 80
  episode_steps: 200
model:
  kind: sfda7
learner:
  shared_params: false
  batch_size: 32
  updates_per_step: 1.0
  eps_start: 0.1
train:
  episodes: 20000
  n_envs: 16
  seed: 0
  threads: 1
  dc_sampler: rich
  init_from: models/sfda7_iqn.pt
  checkpoint_every: 32
  keep_checkpoints: 3
  run_dir: runs
