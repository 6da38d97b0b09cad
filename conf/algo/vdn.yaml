# Recurrent agents, team reward, Q_team = sum of Q_i.
defaults:
  - algo_schema
name: vdn
