# The paper's scale: 100,000 episodes per cell, epsilon annealed over 10,000 episodes.
defaults:
  - budget_schema
name: paper
total_frames: 5_000_000
num_envs: 16
eval_every: 50_000
eps_anneal_frames: 500_000
learning_starts: 1_600
