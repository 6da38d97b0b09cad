# SPEC §8.5: the headline around no-fly zones (§8.4): five discs (radius 3-5) shipped in
# envs/data/obstacles_search.csv, off the Table 3 cluster; inside one costs 50 per step.
defaults:
  - env_schema
name: obstacles
spawn: random
layout: fixed
obstacles_file: obstacles_search.csv
