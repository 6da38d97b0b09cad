algo: dqn
objective: mean over tuning seeds of mean targets found over the last 5 evaluations
best_value: 14.954999923706055
best_trial: 7
trials_complete: 16
trials_failed: 0
trial_seconds_total: 2918.1
values:
  batch_episodes: 8
  gamma: 0.95
  lr: 0.0029642315716168813
  reward_scale: 0.01
  target_update: soft
  tau: 0.009587758360713928
  updates_per_episode: 8
