algo: podqn
study: podqn
scenario: unknown
seeds:
- 200
- 201
- 202
rule: highest mean over the confirmation seeds; the incumbent wins ties
protocol:
  budget: tune
  total_frames: 40000
  eps_anneal_frames: 20000
  n_uavs: 3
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
    200: 9.279999923706054
    201: 9.529999923706054
    202: 8.540000057220459
  confirm_mean: 9.116666634877523
- label: trial27
  trial: 27
  study_value: 10.819999980926514
  values:
    batch_episodes: 8
    gamma: 0.95
    lr: 0.0047688178832788865
    reward_scale: 1.0
    target_update: soft
    tau: 0.03759686727063135
    updates_per_episode: 16
  confirm_scores:
    200: 8.610000038146973
    201: 9.169999885559083
    202: 8.679999923706054
  confirm_mean: 8.81999994913737
- label: trial21
  trial: 21
  study_value: 10.59000015258789
  values:
    batch_episodes: 8
    gamma: 0.95
    lr: 0.002735397415495043
    reward_scale: 1.0
    target_update: soft
    tau: 0.019836490408740536
    updates_per_episode: 16
  confirm_scores:
    200: 8.479999828338624
    201: 10.920000076293945
    202: 9.300000190734863
  confirm_mean: 9.56666669845581
- label: trial26
  trial: 26
  study_value: 10.544999980926512
  values:
    batch_episodes: 8
    gamma: 0.95
    lr: 0.0027398788963993114
    reward_scale: 1.0
    target_update: soft
    tau: 0.030288718183135655
    updates_per_episode: 16
  confirm_scores:
    200: 9.59000015258789
    201: 9.370000076293945
    202: 9.110000133514404
  confirm_mean: 9.356666787465413
