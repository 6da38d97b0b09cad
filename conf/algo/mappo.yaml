# MAPPO (SPEC §10): IPPO with a centralised critic (every UAV's observation).
# Untuned: PPOConfig's defaults (MAPPO's paper values, 200 envs).
defaults:
  - mappo_schema
name: mappo
