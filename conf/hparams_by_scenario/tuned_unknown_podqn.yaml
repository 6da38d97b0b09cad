# @package algo
# podqn's defaults on env=unknown (SPEC §9): trial 21 of
# results/tuning/unknown/podqn_trials.csv (objective 10.59), confirmed on fresh
# seeds at 9.57 (podqn_confirm.yaml); written by `benchmarks.confirm --adopt`.
batch_episodes: 8
gamma: 0.95
lr: 0.002735397415495043
reward_scale: 1.0
target_update: soft
tau: 0.019836490408740536
updates_per_episode: 16
