# PODQN (Table 1's network): recurrent dueling double DQN.
# Tuned defaults (SPEC §7): the best trial of results/tuning/search/podqn_best.yaml
# (objective 12.32, trial 4); `hparams=paper` restores Table 1.
defaults:
  - podqn_schema
name: podqn
batch_episodes: 4
gamma: 0.95
lr: 0.002596496032203409
reward_scale: 0.01
target_update: soft
tau: 0.040667647191329634
updates_per_episode: 8
