# sfDA6-IQN (the baseline) on the paper's 49 x 25 map (paper §V-A, Table I; baseline code for the rest).
# Values not listed take the dataclass defaults in sfda_ros/core/config.py, which are the
# paper / baseline values (lr 1e-3, Adam eps 1e-8, gamma 0.9, N = N' = K = 4, kappa 1,
# double DQN, grad clip 0.1, replay 100,000 per learner, warm-up 1,000 steps, eps 1.0 -> 0.05
# x 0.998 per episode, hard target sync every episode = every 200 env steps).
#
# Throughput deviation (the only one): the paper makes one batch-32 update per env step per
# learner (replay ratio 32 samples per transition). On a 2-core CPU that is ~10x too slow for
# a 20,000-episode run, so this config steps B = 16 environments together and makes one
# batch-32 update per learner per vector step (replay ratio 2). The paper schedule is
# --set train.n_envs=1 --set learner.updates_per_step=1.
game:
  map: central_room
  n_agents: 4
  n_objects: 80
  episode_steps: 200
model:
  kind: sfda6
learner:
  shared_params: false      # one network per agent, as in the paper
  batch_size: 32            # paper Table I
  updates_per_step: 1.0     # per vector step of n_envs environments (see above)
train:
  episodes: 20000           # paper: 20,000 episodes = 4 M env steps
  n_envs: 16
  seed: 0
  threads: 1
  checkpoint_every: 32
  keep_checkpoints: 3
  run_dir: runs
