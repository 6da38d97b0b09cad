algo: podqn
objective: mean over tuning seeds of mean targets found over the last 5 evaluations
best_value: 12.320000076293946
best_trial: 4
trials_complete: 16
trials_failed: 0
trial_seconds_total: 7327.3
values:
  batch_episodes: 4
  gamma: 0.95
  lr: 0.002596496032203409
  reward_scale: 0.01
  target_update: soft
  tau: 0.040667647191329634
  updates_per_episode: 8
