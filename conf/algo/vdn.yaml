# Recurrent agents, team reward, Q_team = sum of Q_i.
defaults:
  - vdn_schema
name: vdn
