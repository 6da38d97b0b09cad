# Double DQN target (online argmax, target value).
defaults:
  - algo_schema
name: double_dqn
