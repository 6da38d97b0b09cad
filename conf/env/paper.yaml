# The paper's scenario (Tables 2 and 3): corner spawn, the listed layout (jittered).
# It reproduces Table 4; it does not measure search (SPEC §6).
defaults:
  - env_schema
name: paper
spawn: corner
layout: fixed
