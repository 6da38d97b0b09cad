# @package _global_
# The default: each learner's tuned values, as conf/algo/<name>.yaml sets them (SPEC §7).
