# Tracking a prior that drifts (SPEC §6): random spawn, the listed layout, and every
# target random-walks 0.3 per step.
defaults:
  - env_schema
name: dynamic
spawn: random
layout: fixed
target_speed: 0.3
