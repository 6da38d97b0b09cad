# @package _global_
# Every learner with the values tuned on env=search (conf/algo/<name>.yaml), on every
# scenario, even one with its own study (conf/hparams_by_scenario/): the comparison of
# tuning per scenario against tuning once.
