# Recurrent agents, team reward, monotonic mixer on the global state.
# Tuned defaults (SPEC §7): the best trial of results/tuning/search/qmix_best.yaml
# (objective 13.68, trial 13); `hparams=paper` restores Table 1.
defaults:
  - qmix_schema
name: qmix
batch_episodes: 16
gamma: 0.95
lr: 0.001345398983429762
reward_scale: 0.01
target_update: soft
tau: 0.04139936147660677
updates_per_episode: 4
