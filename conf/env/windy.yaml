# SPEC §8.5: the headline under an unseen drift (§8.3): wind 0.3 per step from a heading
# drawn per episode, plus N(0, 0.1^2) gusts per UAV and axis.
defaults:
  - env_schema
name: windy
spawn: random
layout: fixed
wind_speed: 0.3
wind_gust: 0.1
