# Every cell in seconds: for CI and for checking that a sweep runs end to end.
defaults:
  - budget_schema
name: smoke
total_frames: 1600
num_envs: 8
eval_every: 800
eval_episodes: 20
eps_anneal_frames: 1600
learning_starts: 400
# No end-of-run absolute metric: seconds per run that CI and tuning trials do not need.
absolute_episodes: 0
