# PODQN (Table 1): recurrent dueling double DQN, soft target update tau = 0.05.
defaults:
  - podqn_schema
name: podqn
target_update: soft
tau: 0.05
