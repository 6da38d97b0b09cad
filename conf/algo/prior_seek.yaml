# Reference policy (SPEC §6): fly to a ring around the listed targets' centroid, then orbit (no learning).
defaults:
  - prior_seek_schema
name: prior_seek
