# Dueling head (TorchRL DuelingMlpDQNet), DQN target.
defaults:
  - algo_schema
name: dueling_dqn
