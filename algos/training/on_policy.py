"""The on-policy update (SPEC §10): GAE on the batch just collected, then PPO epochs.

collect num_envs x t_limit frames (`Cell.collect`) -> per-agent advantages (`advantages`)
-> `epochs` passes of `minibatches` shuffled minibatches through `ClipPPOLoss` -> record,
evaluate, checkpoint (`Cell.record`). Everything but the update is the off-policy loop's:
env and scenario composition, evaluation, run folders, identity, checkpoints, preemption,
loggers and the report. A batch starts from fresh episodes (the collector resets at each
iteration), so a checkpoint between batches (networks, Adam, generators) resumes bit-exactly,
as for the Q-learners.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase

from algos.training.components import DivergenceError

AGENT_FLAGS = ("done", "terminated")


def advantages(batch: TensorDictBase, gae, reward_scale: float) -> TensorDictBase:
    """`batch` `[B, T]` with "advantage" and "value_target" `[B, T, n, 1]`.

    The env's done flags are per env (root), its rewards per UAV: GAE needs both per
    agent, so the flags are expanded to ("next", "agents", ...) (TORCHRL_NOTES). Rewards
    are scaled here, inside the loss only; the env's own keys stay in env units.
    """
    nxt = batch.get("next")
    reward = nxt.get(("agents", "reward"))
    n_agents = reward.shape[-2]
    for flag in AGENT_FLAGS:
        root = nxt.get(flag)
        nxt.set(("agents", flag), root.unsqueeze(-2).expand(*root.shape[:-1], n_agents, 1))
    nxt.set(("agents", "reward"), reward * reward_scale)
    with torch.no_grad():
        gae(batch)
    nxt.set(("agents", "reward"), reward)
    return batch


def ppo_update(cell) -> list[float]:
    """The PPO epochs of one collected batch on `cell`'s learner; the minibatch losses.

    Raises `DivergenceError` on a non-finite loss or gradient (the last checkpoint, before
    this batch, stays as it was)."""
    config, loss_module, optimizer = cell.cfg.algo, cell.loss_module, cell.optimizer
    data = advantages(cell.rollout, cell.advantage, config.reward_scale).reshape(-1)
    cell.rollout = None
    size = math.ceil(data.shape[0] / config.minibatches)
    params = list(loss_module.parameters())
    losses = []
    for _ in range(config.epochs):
        for indices in torch.randperm(data.shape[0], device=data.device).split(size):
            terms = loss_module(data[indices])
            loss = terms["loss_objective"] + terms["loss_critic"] + terms["loss_entropy"]
            loss.backward()
            norm = torch.nn.utils.clip_grad_norm_(params, config.grad_clip)
            if not (torch.isfinite(loss) and torch.isfinite(norm)):
                optimizer.zero_grad(set_to_none=True)
                raise DivergenceError(f"non-finite loss {loss.item()} / gradient norm {norm}")
            optimizer.step()
            optimizer.zero_grad(set_to_none=True)
            losses.append(loss.item())
    return losses
