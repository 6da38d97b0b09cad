algo: dqn
study: dqn
scenario: unknown
seeds:
- 200
- 201
- 202
rule: highest mean over the confirmation seeds; the incumbent wins ties
winner: trial19
adopt: true
adopted: true
candidates:
- label: incumbent
  trial: null
  study_value: null
  values:
    batch_episodes: 8
    gamma: 0.95
    hard_update_interval: 200
    lr: 0.0029642315716168813
    reward_scale: 0.01
    target_update: soft
    tau: 0.009587758360713928
    updates_per_episode: 8.0
  confirm_scores:
    200: 10.9
    201: 12.609999847412109
    202: 10.54000015258789
  confirm_mean: 11.35
- label: trial22
  trial: 22
  study_value: 12.620000076293945
  values:
    batch_episodes: 8
    gamma: 0.95
    lr: 0.0008263134234611901
    reward_scale: 0.01
    target_update: soft
    tau: 0.01745522800460069
    updates_per_episode: 16
  confirm_scores:
    200: 11.59000015258789
    201: 12.420000076293945
    202: 10.2
  confirm_mean: 11.40333340962728
- label: trial19
  trial: 19
  study_value: 12.57499990463257
  values:
    batch_episodes: 8
    gamma: 0.95
    lr: 0.0008168600810613839
    reward_scale: 0.01
    target_update: soft
    tau: 0.005280011399052114
    updates_per_episode: 16
  confirm_scores:
    200: 11.129999923706055
    201: 13.289999961853027
    202: 10.610000038146973
  confirm_mean: 11.676666641235352
- label: trial12
  trial: 12
  study_value: 12.304999923706056
  values:
    batch_episodes: 16
    gamma: 0.9
    hard_update_interval: 100
    lr: 0.0017911125758096392
    reward_scale: 0.1
    target_update: hard
    updates_per_episode: 8
  confirm_scores:
    200: 11.630000114440918
    201: 11.539999961853027
    202: 11.360000038146973
  confirm_mean: 11.510000038146972
