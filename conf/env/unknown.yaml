# The listed cluster at an unknown place (SPEC §6): random spawn, the whole layout
# translated by one random offset per episode. Search plus memory.
defaults:
  - env_schema
name: unknown
spawn: random
layout: shifted
