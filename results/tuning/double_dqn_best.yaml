algo: double_dqn
objective: mean over tuning seeds of mean targets found over the last 5 evaluations
best_value: 14.924999809265138
best_trial: 12
trials_complete: 16
trials_failed: 0
trial_seconds_total: 2803.5
values:
  batch_episodes: 32
  gamma: 0.95
  lr: 0.002827254142499341
  reward_scale: 0.01
  target_update: soft
  tau: 0.023408044186278766
  updates_per_episode: 8
