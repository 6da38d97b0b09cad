# Double DQN target (online argmax, target value).
defaults:
  - double_dqn_schema
name: double_dqn
