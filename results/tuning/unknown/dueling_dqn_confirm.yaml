algo: dueling_dqn
study: dueling_dqn
scenario: unknown
seeds:
- 200
- 201
- 202
rule: highest mean over the confirmation seeds; the incumbent wins ties
winner: trial9
adopt: true
adopted: true
candidates:
- label: incumbent
  trial: null
  study_value: null
  values:
    batch_episodes: 8
    gamma: 0.9
    hard_update_interval: 50
    lr: 0.0006761877507780876
    reward_scale: 0.1
    target_update: hard
    updates_per_episode: 8.0
  confirm_scores:
    200: 11.460000038146973
    201: 12.310000038146972
    202: 9.8
  confirm_mean: 11.190000025431315
- label: trial21
  trial: 21
  study_value: 12.369999885559082
  values:
    batch_episodes: 16
    gamma: 0.9
    hard_update_interval: 100
    lr: 0.0011723593534771364
    reward_scale: 0.1
    target_update: hard
    updates_per_episode: 16
  confirm_scores:
    200: 10.830000114440917
    201: 12.020000076293945
    202: 9.890000152587891
  confirm_mean: 10.913333447774251
- label: trial9
  trial: 9
  study_value: 12.044999980926514
  values:
    batch_episodes: 16
    gamma: 0.9
    hard_update_interval: 100
    lr: 0.0017172960976177206
    reward_scale: 0.1
    target_update: hard
    updates_per_episode: 8
  confirm_scores:
    200: 11.34000015258789
    201: 12.44000015258789
    202: 10.85
  confirm_mean: 11.543333435058594
- label: trial16
  trial: 16
  study_value: 12.025000095367432
  values:
    batch_episodes: 16
    gamma: 0.9
    hard_update_interval: 400
    lr: 0.0002828189766632632
    reward_scale: 0.1
    target_update: hard
    updates_per_episode: 16
  confirm_scores:
    200: 11.420000076293945
    201: 11.529999923706054
    202: 9.890000152587891
  confirm_mean: 10.946666717529297
