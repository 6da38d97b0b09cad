# @package hydra.sweeper.params
# The search space of the committed env=search studies (results/tuning/search/, 16 trials
# each). Five of six best trials sat at its edge (8 updates per episode, lr near 3e-3),
# hence `wide`, the default since; pass --space narrow to continue one of these studies.
algo.lr: tag(log, interval(1e-4, 3e-3))
algo.updates_per_episode: choice(0.5, 1, 2, 4, 8)
algo.batch_episodes: choice(4, 8, 16, 32)
algo.gamma: choice(0.9, 0.95, 0.99)
algo.reward_scale: choice(0.01, 0.1, 1.0)
