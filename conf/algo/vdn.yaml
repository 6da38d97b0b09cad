# Recurrent agents, team reward, Q_team = sum of Q_i.
# Tuned defaults (SPEC §7): the best trial of results/tuning/search/vdn_best.yaml
# (objective 12.74, trial 4); `hparams=paper` restores Table 1.
defaults:
  - vdn_schema
name: vdn
batch_episodes: 4
gamma: 0.95
lr: 0.002596496032203409
reward_scale: 0.01
target_update: soft
tau: 0.040667647191329634
updates_per_episode: 8
