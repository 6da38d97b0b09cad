algo: podqn
study: podqn
scenario: unknown
space: wide
objective: mean over tuning seeds of mean targets found over the last 5 evaluations
best_value: 10.819999980926514
best_trial: 27
trials_planned: 24
trials_complete: 24
trials_failed: 0
trials_interrupted: 4
trial_seconds_total: 20703.6
values:
  batch_episodes: 8
  gamma: 0.95
  lr: 0.0047688178832788865
  reward_scale: 1.0
  target_update: soft
  tau: 0.03759686727063135
  updates_per_episode: 16
distributions:
  batch_episodes:
    choices:
    - 4
    - 8
    - 16
    - 32
  gamma:
    choices:
    - 0.9
    - 0.95
    - 0.99
  hard_update_interval:
    choices:
    - 50
    - 100
    - 200
    - 400
  lr:
    low: 0.0001
    high: 0.005
    log: true
  reward_scale:
    choices:
    - 0.01
    - 0.1
    - 1.0
  target_update:
    choices:
    - hard
    - soft
  tau:
    low: 0.005
    high: 0.1
    log: true
  updates_per_episode:
    choices:
    - 0.5
    - 1
    - 2
    - 4
    - 8
    - 16
