algo: podqn
study: podqn@front_end=linear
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
    batch_episodes: 4
    gamma: 0.95
    lr: 0.002596496032203409
    reward_scale: 0.01
    target_update: soft
    tau: 0.040667647191329634
    updates_per_episode: 8.0
  confirm_scores:
    200: 11.619999885559082
    201: 10.660000038146972
    202: 11.1
  confirm_mean: 11.126666641235351
- label: trial19
  trial: 19
  study_value: 12.544999980926514
  values:
    batch_episodes: 4
    gamma: 0.95
    lr: 0.0030965027890683563
    reward_scale: 0.01
    target_update: soft
    tau: 0.0059666919038725225
    updates_per_episode: 16
  confirm_scores:
    200: 12.019999885559082
    201: 11.229999923706055
    202: 8.629999923706055
  confirm_mean: 10.626666577657064
- label: trial21
  trial: 21
  study_value: 12.294999885559083
  values:
    batch_episodes: 4
    gamma: 0.95
    lr: 0.002792239314262758
    reward_scale: 0.01
    target_update: soft
    tau: 0.0056026997940273075
    updates_per_episode: 16
  confirm_scores:
    200: 11.910000228881836
    201: 11.860000038146973
    202: 10.679999923706054
  confirm_mean: 11.48333339691162
- label: trial20
  trial: 20
  study_value: 12.059999942779541
  values:
    batch_episodes: 4
    gamma: 0.95
    lr: 0.0033391945086584207
    reward_scale: 0.01
    target_update: soft
    tau: 0.005657313256979
    updates_per_episode: 16
  confirm_scores:
    200: 10.800000190734863
    201: 11.70999984741211
    202: 8.750000095367431
  confirm_mean: 10.420000044504802
