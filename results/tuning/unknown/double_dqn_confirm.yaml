algo: double_dqn
study: double_dqn
scenario: unknown
seeds:
- 200
- 201
- 202
rule: highest mean over the confirmation seeds; the incumbent wins ties
winner: trial21
adopt: true
adopted: true
candidates:
- label: incumbent
  trial: null
  study_value: null
  values:
    batch_episodes: 32
    gamma: 0.95
    hard_update_interval: 200
    lr: 0.002827254142499341
    reward_scale: 0.01
    target_update: soft
    updates_per_episode: 8.0
  confirm_scores:
    200: 11.719999885559082
    201: 12.319999885559081
    202: 11.229999923706055
  confirm_mean: 11.756666564941407
- label: trial13
  trial: 13
  study_value: 12.530000114440917
  values:
    batch_episodes: 16
    gamma: 0.9
    hard_update_interval: 100
    lr: 0.0020988610277653044
    reward_scale: 0.1
    target_update: hard
    updates_per_episode: 8
  confirm_scores:
    200: 11.429999923706054
    201: 12.069999885559081
    202: 9.560000038146972
  confirm_mean: 11.01999994913737
- label: trial21
  trial: 21
  study_value: 12.525000095367432
  values:
    batch_episodes: 16
    gamma: 0.9
    hard_update_interval: 100
    lr: 0.0023597187031097035
    reward_scale: 0.1
    target_update: hard
    updates_per_episode: 8
  confirm_scores:
    200: 11.4
    201: 13.05
    202: 11.599999809265137
  confirm_mean: 12.01666660308838
- label: trial23
  trial: 23
  study_value: 12.145000076293945
  values:
    batch_episodes: 16
    gamma: 0.9
    hard_update_interval: 100
    lr: 0.004539890501542042
    reward_scale: 0.1
    target_update: hard
    updates_per_episode: 8
  confirm_scores:
    200: 12.19000015258789
    201: 12.65
    202: 10.65999984741211
  confirm_mean: 11.833333333333334
