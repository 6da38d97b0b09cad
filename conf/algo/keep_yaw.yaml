# Reference policy (SPEC §6): always action 0, keep the yaw (no network, no learning).
defaults:
  - keep_yaw_schema
name: keep_yaw
