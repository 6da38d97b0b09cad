# Double DQN target (online argmax, target value).
# Tuned defaults (SPEC §7): the best trial of results/tuning/search/double_dqn_best.yaml
# (objective 14.92, trial 12); `hparams=paper` restores Table 1.
defaults:
  - double_dqn_schema
name: double_dqn
batch_episodes: 32
gamma: 0.95
lr: 0.002827254142499341
reward_scale: 0.01
target_update: soft
tau: 0.023408044186278766
updates_per_episode: 8
