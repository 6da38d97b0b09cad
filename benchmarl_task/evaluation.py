"""Our greedy evaluation protocol (SPEC §4), for BenchMARL policies.

`evaluate` is `algos.training.evaluation.evaluate` verbatim: that module cannot be imported from
the BenchMARL venv (importing `algos` pulls in the main stack's torchrl 0.15 API), and
tests/test_benchmarl.py checks that the two give identical numbers. The protocol: the
evaluation env holds `EVAL_EPISODES` episodes, one per batch row, and is reseeded with
the run seed + `EVAL_SEED_OFFSET` before every evaluation, so every evaluation of every
algorithm (ours and BenchMARL's) sees the same 20 target layouts and spawns; actions are
deterministic (greedy Q, or the mode of a stochastic policy).
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

from envs.uav_search import EPISODE_METRICS  # the env's own metric list (torchrl-version free)

EVAL_SEED_OFFSET = 1_000_003  # algos.training.components.EVAL_SEED_OFFSET
EVAL_EPISODES = 20  # every budget of conf/budget evaluates on 20 episodes


@torch.no_grad()
def evaluate(actor: TensorDictModuleBase, env: EnvBase, seed: int, t_limit: int) -> dict:
    """Mean targets found, team episode reward, success rate and episode length.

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
