# @package hydra.sweeper.params
# The default search space (SPEC §9): `narrow` widened where its studies sat at the edge,
# up to 16 updates per episode and lr 5e-3; the other axes unchanged.
algo.lr: tag(log, interval(1e-4, 5e-3))
algo.updates_per_episode: choice(0.5, 1, 2, 4, 8, 16)
algo.batch_episodes: choice(4, 8, 16, 32)
algo.gamma: choice(0.9, 0.95, 0.99)
algo.reward_scale: choice(0.01, 0.1, 1.0)
