# The tuning budget (SPEC §7): one budget for every learner's study, small enough that a
# study of 16-24 trials x 2 seeds fits in about an hour of this 2-core machine.
defaults:
  - budget_schema
name: tune
total_frames: 40_000
num_envs: 16
eval_every: 4_000
eval_episodes: 20
eps_anneal_frames: 20_000
learning_starts: 1_600
checkpoint_every: 20_000
# No end-of-run absolute metric: seconds per run that CI and tuning trials do not need.
absolute_episodes: 0
