# @package algo
# double_dqn's defaults on env=unknown (SPEC §9): trial 21 of
# results/tuning/unknown/double_dqn_trials.csv (objective 12.53), confirmed on fresh
# seeds at 12.02 (double_dqn_confirm.yaml); written by `benchmarks.confirm --adopt`.
batch_episodes: 16
gamma: 0.9
hard_update_interval: 100
lr: 0.0023597187031097035
reward_scale: 0.1
target_update: hard
updates_per_episode: 8
