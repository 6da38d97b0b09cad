# Recurrent agents, team reward, monotonic mixer on the global state.
defaults:
  - algo_schema
name: qmix
