# @package _global_
# The default: each learner's tuned values, as conf/algo/<name>.yaml sets them (SPEC §7),
# with a scenario's own where its study exists (conf/hparams_by_scenario/, SPEC §9).
