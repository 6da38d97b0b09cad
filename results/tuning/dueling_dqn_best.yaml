algo: dueling_dqn
objective: mean over tuning seeds of mean targets found over the last 5 evaluations
best_value: 14.989999961853027
best_trial: 7
trials_complete: 16
trials_failed: 0
trial_seconds_total: 1498.9
values:
  batch_episodes: 8
  gamma: 0.9
  hard_update_interval: 50
  lr: 0.0006761877507780876
  reward_scale: 0.1
  target_update: hard
  updates_per_episode: 8
