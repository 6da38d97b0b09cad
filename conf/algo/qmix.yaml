# Recurrent agents, team reward, monotonic mixer on the global state.
defaults:
  - qmix_schema
name: qmix
