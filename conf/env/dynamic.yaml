# Dynamic-target study: every target random-walks 0.3 per step.
defaults:
  - env_schema
target_speed: 0.3
