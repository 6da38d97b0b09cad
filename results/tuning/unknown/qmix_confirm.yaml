algo: qmix
study: qmix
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
winner: incumbent
adopt: false
adopted: false
candidates:
- label: incumbent
  trial: null
  study_value: null
  values:
    batch_episodes: 16
    gamma: 0.95
    hard_update_interval: 200
    lr: 0.001345398983429762
    reward_scale: 0.01
    target_update: soft
    tau: 0.04139936147660677
    updates_per_episode: 4.0
  confirm_scores:
    200: 11.020000076293945
    201: 12.930000114440919
    202: 10.979999923706055
  confirm_mean: 11.643333371480304
- label: trial22
  trial: 22
  study_value: 11.925
  values:
    batch_episodes: 4
    gamma: 0.95
    lr: 0.0006228544604874778
    reward_scale: 0.01
    target_update: soft
    tau: 0.012213092038040132
    updates_per_episode: 8
  confirm_scores:
    200: 11.789999961853027
    201: 10.910000038146972
    202: 10.099999809265137
  confirm_mean: 10.933333269755046
- label: trial23
  trial: 23
  study_value: 11.475
  values:
    batch_episodes: 4
    gamma: 0.95
    lr: 0.00039310545014461216
    reward_scale: 0.01
    target_update: soft
    tau: 0.01089361065411451
    updates_per_episode: 8
  confirm_scores:
    200: 11.90999984741211
    201: 10.879999923706055
    202: 9.329999923706055
  confirm_mean: 10.706666564941406
- label: trial14
  trial: 14
  study_value: 11.164999961853027
  values:
    batch_episodes: 8
    gamma: 0.95
    hard_update_interval: 50
    lr: 0.0021702471938911455
    reward_scale: 0.01
    target_update: hard
    updates_per_episode: 2
  confirm_scores:
    200: 10.519999885559082
    201: 10.19000015258789
    202: 9.429999923706054
  confirm_mean: 10.046666653951009
