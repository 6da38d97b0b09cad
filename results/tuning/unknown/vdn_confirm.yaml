algo: vdn
study: vdn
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
winner: trial8
adopt: true
adopted: true
candidates:
- label: incumbent
  trial: null
  study_value: null
  values:
    batch_episodes: 4
    gamma: 0.95
    hard_update_interval: 200
    lr: 0.002596496032203409
    reward_scale: 0.01
    target_update: soft
    tau: 0.040667647191329634
    updates_per_episode: 8.0
  confirm_scores:
    200: 10.94000015258789
    201: 13.039999961853027
    202: 9.880000114440918
  confirm_mean: 11.286666742960612
- label: trial24
  trial: 24
  study_value: 12.469999980926513
  values:
    batch_episodes: 4
    gamma: 0.99
    lr: 0.003042944904546994
    reward_scale: 0.01
    target_update: soft
    tau: 0.005608236295182169
    updates_per_episode: 8
  confirm_scores:
    200: 10.410000038146972
    201: 11.849999809265137
    202: 10.649999809265136
  confirm_mean: 10.969999885559082
- label: trial14
  trial: 14
  study_value: 12.205000114440917
  values:
    batch_episodes: 4
    gamma: 0.95
    hard_update_interval: 50
    lr: 0.0023123913096469583
    reward_scale: 0.01
    target_update: hard
    updates_per_episode: 8
  confirm_scores:
    200: 11.45
    201: 11.730000114440918
    202: 10.410000038146972
  confirm_mean: 11.196666717529297
- label: trial8
  trial: 8
  study_value: 12.09000005722046
  values:
    batch_episodes: 4
    gamma: 0.95
    hard_update_interval: 50
    lr: 0.004669431514792769
    reward_scale: 0.01
    target_update: hard
    updates_per_episode: 8
  confirm_scores:
    200: 11.80999984741211
    201: 11.429999923706054
    202: 10.629999923706055
  confirm_mean: 11.289999898274738
