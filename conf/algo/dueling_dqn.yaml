# Dueling head (TorchRL DuelingMlpDQNet), DQN target.
# Tuned defaults (SPEC §7): the best trial of results/tuning/search/dueling_dqn_best.yaml
# (objective 14.99, trial 7); `hparams=paper` restores Table 1.
defaults:
  - dueling_dqn_schema
name: dueling_dqn
batch_episodes: 8
gamma: 0.9
hard_update_interval: 50
lr: 0.0006761877507780876
reward_scale: 0.1
target_update: hard
updates_per_episode: 8
