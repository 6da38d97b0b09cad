# 4x the default budget (6,400 episodes), for learners still improving at the default's
# end. total_frames and eps_anneal_frames scale 4x (epsilon reaches its floor halfway, as
# in the default). eval_every scales 2x: 41 evaluations instead of 21, so a cell's score
# (its last 5 evaluations) covers the last 32,000 frames, an eighth of the run.
# checkpoint_every scales 2x, staying at every 5th evaluation as in the default: a
# preempted cell loses at most an eighth of its run, and each checkpoint carries a replay
# snapshot of up to the buffer's 3,000 episodes. learning_starts, num_envs and
# eval_episodes are per-batch quantities and stay.
defaults:
  - budget_schema
name: long
total_frames: 320_000
num_envs: 16
eval_every: 8_000
eval_episodes: 20
eps_anneal_frames: 160_000
learning_starts: 1_600
checkpoint_every: 40_000
