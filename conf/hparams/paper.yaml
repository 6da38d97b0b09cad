# @package _global_
# The paper's Table 1 settings for every learner (SPEC §7: one override away). The values
# live in conf/hparams_by_algo/paper_<name>.yaml; non-learning entries have none to set.
