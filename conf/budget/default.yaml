# A cell in about 1-2 minutes on one core of a 2-core CPU, long enough that
# PODQN clearly learns: 1,600 episodes, epsilon annealed over the first half.
defaults:
  - budget_schema
name: default
total_frames: 80_000
num_envs: 16
eval_every: 4_000
eval_episodes: 20
eps_anneal_frames: 40_000
learning_starts: 1_600
checkpoint_every: 20_000
