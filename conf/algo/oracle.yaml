# Ceiling (SPEC §9): prior_seek aimed at the centroid of the episode's true targets, read
# from the env's global state (no learning). Shown in every table; never the normaliser.
defaults:
  - oracle_schema
name: oracle
