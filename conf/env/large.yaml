# Beyond five UAVs (issue 25): a 100 x 100 map, 100 steps, random spawn, and 45 targets
# in three clusters of Table 3's shape, each translated by whole units to its own part of
# the map (envs/data/large_targets.csv: Table 3 + (-13, 34), (36, 38), (26, -12)); the
# whole layout is shifted by one random offset per episode (up to about 20 units each way),
# as in `unknown`: search at scale. 10 UAVs by default; 20 work too.
defaults:
  - env_schema
name: large
n_uavs: 10
width: 100.0
height: 100.0
t_limit: 100
spawn: random
layout: shifted
targets_file: large_targets.csv
