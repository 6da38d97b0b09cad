# 1,600 episodes, epsilon annealed over the first half: with the tuned defaults every
# learner finds 13.7-15 of 15 targets on env=search. A seed's share of its stacked job
# is 7-320 s on one core (search grid: DQN 54-76 s; Double DQN at batch 32 and
# PODQN / QMIX at 5 UAVs 230-320 s), within the 10-minute cell limit.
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
