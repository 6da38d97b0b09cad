# Independent DQN with a shared MLP.
# Tuned defaults (SPEC §7): the best trial of results/tuning/search/dqn_best.yaml
# (objective 14.95, trial 7); `hparams=paper` restores Table 1.
defaults:
  - dqn_schema
name: dqn
batch_episodes: 8
gamma: 0.95
lr: 0.0029642315716168813
reward_scale: 0.01
target_update: soft
tau: 0.009587758360713928
updates_per_episode: 8
