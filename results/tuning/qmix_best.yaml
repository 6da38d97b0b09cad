algo: qmix
objective: mean over tuning seeds of mean targets found over the last 5 evaluations
best_value: 13.680000019073486
best_trial: 13
trials_complete: 16
trials_failed: 0
trial_seconds_total: 7867.7
values:
  batch_episodes: 16
  gamma: 0.95
  lr: 0.001345398983429762
  reward_scale: 0.01
  target_update: soft
  tau: 0.04139936147660677
  updates_per_episode: 4
