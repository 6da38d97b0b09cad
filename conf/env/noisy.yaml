# SPEC §8.5: the headline with an unreliable sensor (§8.1): a target in range is detected
# with probability 0.8 * (1 - 0.5 d / r), and 5% of readings count one phantom target.
defaults:
  - env_schema
name: noisy
spawn: random
layout: fixed
detect_prob: 0.8
detect_falloff: 0.5
false_alarm_prob: 0.05
