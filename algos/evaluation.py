"""Greedy evaluation (SPEC §4): N episodes on a separately seeded env, epsilon 0."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

from envs.uav_search import EPISODE_METRICS


@torch.no_grad()
def evaluate(actor: TensorDictModuleBase, env: EnvBase, seed: int, t_limit: int) -> dict:
    """The mean over episodes of every `EPISODE_METRICS` statistic at the episode's end.

    The env holds one episode per batch row. It is reseeded with the same seed at every
    evaluation, so every evaluation of every algorithm sees the same target layouts
    (common random numbers make curves comparable and less noisy).
    """
    env.set_seed(seed)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(
            max_steps=t_limit, policy=actor, break_when_any_done=False, auto_cast_to_device=True
        )
    done = rollout.get(("next", "done")).squeeze(-1)  # [B, T]; each row ends by t_limit
    first_end = done.to(torch.int8).argmax(dim=-1)
    rows = torch.arange(done.shape[0], device=done.device)
    stats = rollout.get(("next", "stats"))[rows, first_end]
    return {key: stats.get(key).float().mean().item() for key in EPISODE_METRICS}
