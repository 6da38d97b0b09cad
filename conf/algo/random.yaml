# Uniform random actions (no learning).
defaults:
  - algo_schema
name: random
