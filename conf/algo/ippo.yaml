# IPPO (SPEC §10): clipped PPO, one policy shared by every UAV, each UAV's critic on its
# own observation. Untuned: PPOConfig's defaults (MAPPO's paper values, 200 envs).
defaults:
  - ippo_schema
name: ippo
