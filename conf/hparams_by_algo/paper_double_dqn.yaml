# @package algo
# Table 1 (lr, batch, buffer, epsilon; Adam, clipping at 10) with v1's target-update rule
# for this learner: `hparams=paper` applies it over conf/algo/double_dqn.yaml's tuned values.
lr: 1.0e-4
gamma: 0.99
grad_clip: 10.0
batch_episodes: 32
buffer_episodes: 3000
eps_init: 1.0
eps_min: 0.05
loss_function: l2
reward_scale: 1.0
updates_per_episode: 0.5  # v1's ratio; Algorithm 1 updates every step (50 per episode)
target_update: hard
hard_update_interval: 200
