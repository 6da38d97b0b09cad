# Dueling head (TorchRL DuelingMlpDQNet), DQN target.
defaults:
  - dueling_dqn_schema
name: dueling_dqn
