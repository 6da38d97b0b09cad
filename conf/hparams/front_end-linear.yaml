# @package _global_
# podqn@front_end=linear (SPEC §9 ablation) with its own tuned values where its study was
# confirmed (conf/hparams_by_scenario/front_end-linear_<scenario>_podqn.yaml), search's
# elsewhere; written by `benchmarks.confirm --adopt`.
algo:
  front_end: linear
