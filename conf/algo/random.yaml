# Uniform random actions (no learning).
defaults:
  - random_schema
name: random
