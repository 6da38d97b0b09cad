# Independent DQN with a shared MLP; hard target copy every hard_update_interval updates.
defaults:
  - dqn_schema
name: dqn
