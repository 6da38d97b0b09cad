# A tuning study of one learner on one scenario (SPEC §7, §9), run by
# `make tune ALGO=<name> [SCENARIO=search]`, i.e. benchmarks/tune.py, which runs
#   python -m benchmarks.train --config-name tune -m algo=dqn env=<scenario> tune_space=<space>
# Optuna (TPE) through hydra-optuna-sweeper, with tuning seeds disjoint from the reporting
# seeds; each trial trains every seed of `seeds` and returns the mean over
# seeds of the mean targets found over the last 5 evaluations. The study lives in a
# sqlite file under runs/tuning/, so an interrupted study continues where it stopped.
# Every learner gets the same budget, trial count and search space (conf/tune_space/, where
# it applies: benchmarks/tune_space.py adds the target-update parameters by rule).
defaults:
  - config
  - tune_space: wide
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
  launcher:
    n_jobs: 2
