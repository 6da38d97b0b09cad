# @package algo
# dqn's defaults on env=unknown (SPEC §9): trial 19 of
# results/tuning/unknown/dqn_trials.csv (objective 12.57), confirmed on fresh
# seeds at 11.68 (dqn_confirm.yaml); written by `benchmarks.confirm --adopt`.
batch_episodes: 8
gamma: 0.95
lr: 0.0008168600810613839
reward_scale: 0.01
target_update: soft
tau: 0.005280011399052114
updates_per_episode: 16
