# Dynamic-target study: every target random-walks 0.3 per step.
defaults:
  - env_schema
name: dynamic
target_speed: 0.3
