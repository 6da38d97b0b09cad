# @package algo
# vdn's defaults on env=unknown (SPEC §9): trial 8 of
# results/tuning/unknown/vdn_trials.csv (objective 12.09), confirmed on fresh
# seeds at 11.29 (vdn_confirm.yaml); written by `benchmarks.confirm --adopt`.
batch_episodes: 4
gamma: 0.95
hard_update_interval: 50
lr: 0.004669431514792769
reward_scale: 0.01
target_update: hard
updates_per_episode: 8
