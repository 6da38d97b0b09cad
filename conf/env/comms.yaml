# SPEC §8.5: `unknown` with limited, delayed communication (§8.2): a teammate's reading
# arrives 2 steps late and only if the two were within 15 of each other then. Memory must
# carry what the team saw.
defaults:
  - env_schema
name: comms
spawn: random
layout: shifted
comm_range: 15.0
comm_delay: 2
