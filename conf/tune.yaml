# A tuning study of one learner (SPEC §7), run by `make tune ALGO=<name>`:
#   python -m benchmarks.train --config-name tune -m algo=dqn
# Optuna (TPE) through hydra-optuna-sweeper, on env=search with tuning seeds disjoint from
# the reporting seeds; each trial trains every seed of `seeds` and returns the mean over
# seeds of the mean targets found over the last 5 evaluations. The study lives in a
# sqlite file under runs/tuning/, so an interrupted study continues where it stopped.
# Every learner gets the same budget, trial count and search space (where it applies:
# benchmarks/tune_space.py adds the target-update parameters by rule).
defaults:
  - config
  - override env: search
  - override budget: tune
  - override hydra/sweeper: optuna
  - override hydra/launcher: joblib
  - _self_

seed: 100
seeds: [100, 101]
out_dir: runs/tuning
threads: 1
progress: false

hydra:
  sweeper:
    direction: maximize
    study_name: ${algo.name}
    storage: sqlite:///${out_dir}/${algo.name}.db
    n_trials: 16
    n_jobs: 2
    sampler:
      seed: 74  # benchmarks/tune.py adds the trials already done when resuming
      n_startup_trials: 6
    custom_search_space: benchmarks.tune_space.target_update_space
    params:
      algo.lr: tag(log, interval(1e-4, 3e-3))
      algo.updates_per_episode: choice(0.5, 1, 2, 4, 8)
      algo.batch_episodes: choice(4, 8, 16, 32)
      algo.gamma: choice(0.9, 0.95, 0.99)
      algo.reward_scale: choice(0.01, 0.1, 1.0)
  launcher:
    n_jobs: 2
