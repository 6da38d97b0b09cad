# Reference policy (SPEC §6): UAV i sweeps vertical strip i in lanes ~2*sensor_range apart (no learning).
defaults:
  - lawnmower_schema
name: lawnmower
