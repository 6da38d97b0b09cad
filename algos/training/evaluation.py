"""Greedy evaluation (SPEC §4): N episodes on a separately seeded env, epsilon 0.

`greedy_rollout` is the one place the evaluation episodes are played; `evaluate` scores
them and `benchmarks.replay` (and the trainer's logged video) draws them, so episode k
of a replay is exactly episode k of the run's evaluation.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

from envs.uav_search import EPISODE_METRICS


@torch.no_grad()
def greedy_rollout(
    actor: TensorDictModuleBase, env: EnvBase, seed: int, t_limit: int
) -> TensorDictBase:
    """One greedy episode per batch row, `[B, t_limit]` (rows that end early auto-reset).

    The env is reseeded with the same seed every time, so every evaluation of every
    algorithm sees the same target layouts (common random numbers make curves comparable
    and less noisy).
    """
    env.set_seed(seed)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        return env.rollout(
            max_steps=t_limit, policy=actor, break_when_any_done=False, auto_cast_to_device=True
        )


def first_episode_end(rollout: TensorDictBase) -> torch.Tensor:
    """Index `[B]` of the step at which each row's first episode ended (by t_limit)."""
    done = rollout.get(("next", "done")).squeeze(-1)  # [B, T]
    return done.to(torch.int8).argmax(dim=-1)


def episode_stats(rollout: TensorDictBase) -> TensorDictBase:
    """Each row's first-episode statistics `("stats", ...)` at its final step, `[B]`."""
    first_end = first_episode_end(rollout)
    rows = torch.arange(first_end.shape[0], device=first_end.device)
    stats = rollout.get(("next", "stats"))[rows, first_end]
    stats.set("terminated", rollout.get(("next", "terminated"))[rows, first_end])
    return stats


def evaluate(actor: TensorDictModuleBase, env: EnvBase, seed: int, t_limit: int) -> dict:
    """The mean over episodes of every `EPISODE_METRICS` statistic at the episode's end."""
    stats = episode_stats(greedy_rollout(actor, env, seed, t_limit))
    return {key: stats.get(key).float().mean().item() for key in EPISODE_METRICS}


def episode_states(rollout: TensorDictBase, row: int) -> torch.Tensor:
    """Row `row`'s first episode as global states `[steps + 1, 4n + 3m]`: the reset state,
    then the state after every step (what `envs.animation.trace_from_states` draws)."""
    end = int(first_episode_end(rollout)[row])
    return torch.cat(
        (rollout.get("state")[row, :1], rollout.get(("next", "state"))[row, : end + 1])
    )


def episode_observations(rollout: TensorDictBase, row: int) -> torch.Tensor:
    """Row `row`'s first episode as observations `[steps + 1, n, obs_dim]`, aligned with
    `episode_states` (the renderer fades UAVs out of touch from them, SPEC §8.2)."""
    end = int(first_episode_end(rollout)[row])
    obs = ("agents", "observation")
    return torch.cat((rollout.get(obs)[row, :1], rollout.get(("next", *obs))[row, : end + 1]))


def evaluation_video(
    actor: TensorDictModuleBase, env: EnvBase, seed: int, t_limit: int, label: str, row: int = 0
):
    """Frames `[F, H, W, 3]` (uint8) of evaluation episode `row`, as `benchmarks.replay`
    draws it; for a logger's video of the final policy."""
    from envs.animation import SearchAnimation, trace_from_states  # matplotlib: only here

    rollout = greedy_rollout(actor, env, seed, t_limit)
    states, observations = episode_states(rollout, row), episode_observations(rollout, row)
    config = getattr(env, "base_env", env).config
    trace = trace_from_states(states, config, observations)
    return SearchAnimation([(trace, label)], config).frames()
