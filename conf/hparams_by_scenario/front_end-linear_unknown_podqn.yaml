# @package algo
# podqn@front_end=linear's values on env=unknown with hparams=front_end-linear: trial 21 of
# results/tuning/unknown/podqn@front_end=linear_trials.csv, confirmed on fresh seeds at 11.48
# (podqn@front_end=linear_confirm.yaml); written by `benchmarks.confirm --adopt`.
batch_episodes: 4
gamma: 0.95
lr: 0.002792239314262758
reward_scale: 0.01
target_update: soft
tau: 0.0056026997940273075
updates_per_episode: 16
