# Reference policy (SPEC §6): fly to a ring around the listed targets' centroid, then orbit (no learning).
defaults:
  - algo_schema
name: prior_seek
