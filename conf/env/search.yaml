# The headline scenario (SPEC §6): random positions and headings, the listed layout, so a
# team must fly to a known prior from anywhere.
defaults:
  - env_schema
name: search
spawn: random
layout: fixed
