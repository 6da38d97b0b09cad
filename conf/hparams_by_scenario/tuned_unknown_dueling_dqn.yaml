# @package algo
# dueling_dqn's defaults on env=unknown (SPEC §9): trial 9 of
# results/tuning/unknown/dueling_dqn_trials.csv (objective 12.04), confirmed on fresh
# seeds at 11.54 (dueling_dqn_confirm.yaml); written by `benchmarks.confirm --adopt`.
batch_episodes: 16
gamma: 0.9
hard_update_interval: 100
lr: 0.0017172960976177206
reward_scale: 0.1
target_update: hard
updates_per_episode: 8
