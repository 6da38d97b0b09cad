"""The pieces every training run is built from, each in its own short function.

components (env, policy, replay buffer) -> collector -> loss, target updater, optimizer
-> one gradient update (`algos.training.stacked`). `algos.training.trainer` assembles them into a run; the benchmarks build
them the same way, so what they time is what training runs.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase, is_tensor_collection
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import (
    LazyTensorStorage,
    RandomSampler,
    ReplayBuffer,
    SliceSampler,
    TensorDictReplayBuffer,
)
from torchrl.envs import Compose, EnvBase, TransformedEnv

from algos.base import Algorithm, LearnerConfig
from algos.losses import Batch, batch_tensors
from algos.training.stacked import StackedUpdate
from conf.resources import collection_envs as collection_envs  # re-exported for the loop
from envs import UAVSearchEnv
from envs.uav_search import INDUCTOR_OPTIONS

EVAL_SEED_OFFSET = 1_000_003  # eval env seed = seed + offset: never the training stream
ABSOLUTE_SEED_OFFSET = 2_000_029  # the absolute metric's episodes: neither of the above
ENV_COMPILE = {"warmup": 1, "dynamic": False, "options": INDUCTOR_OPTIONS}
"""`EnvBase.compile` kwargs for `compile_env=true`. warmup=1: the first call (straight
after a reset) runs eagerly, dynamo traces the steady-state layout. dynamic=False: one
static graph per batch size (the training and the evaluation env each get theirs).
fullgraph is impossible: the decision to reset is data-dependent and the reset's draws
run eagerly (README, "Compiled env"). The options are the env's scalar-CPU ones, named
here too because a TransformedEnv's `compile` is TorchRL's own."""


class DivergenceError(RuntimeError):
    """A gradient update produced a non-finite loss or gradient; the run stops."""


def resolve_device(name: str) -> torch.device:
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device={name!r} was asked for but CUDA is not available; use device=cpu")
    if device.type not in ("cpu", "cuda"):
        raise ValueError(f"device must be cpu, cuda or cuda:N, got {name!r}")
    return device


def make_env(cfg, num_envs: int, seed: int, device) -> UAVSearchEnv:
    return UAVSearchEnv(num_envs=num_envs, device=device, seed=seed, config=cfg.env)


def with_transforms(env: UAVSearchEnv, algo: Algorithm, compile_env: bool = False) -> EnvBase:
    """The env the collector or the evaluation steps: `env` with the algorithm's
    transforms, its step_and_maybe_reset compiled by TorchRL if `compile_env` (the
    outermost env is compiled: a TransformedEnv calls its base env's `_step` directly)."""
    transforms = algo.env_transforms()
    outer = TransformedEnv(env, Compose(*transforms)) if transforms else env
    return outer.compile(**ENV_COMPILE) if compile_env else outer


def first_episodes(batch: TensorDictBase) -> TensorDictBase:
    """Keep each env row's first episode, flattened env-major into whole trajectories.

    Rows that finished early were auto-reset and started a second episode that the
    batch cut off; it is dropped, so the buffer only ever holds whole episodes.
    """
    traj_ids = batch.get(("collector", "traj_ids"))
    return batch[traj_ids == traj_ids[:, :1]]


def replay_episodes(batch: TensorDictBase, algo: Algorithm) -> TensorDictBase:
    """A collected batch as the replay buffer stores it: whole episodes, only needed keys."""
    return first_episodes(batch).select(*algo.replay_keys(), strict=False)


def make_policy(algo: Algorithm, device) -> tuple[Any, Any, Any]:
    """(greedy actor, epsilon-greedy module or None, the policy the collector runs)."""
    actor = algo.make_actor().to(device)
    if algo.on_policy:  # a stochastic policy: the collector samples it, evaluation takes its mode
        return actor, None, actor
    exploration = algo.make_exploration().to(device) if algo.learns else None
    policy = TensorDictSequential(actor, exploration) if algo.learns else actor
    return actor, exploration, policy


def make_replay_buffer(cfg, algo: Algorithm, device) -> TensorDictReplayBuffer:
    """Capacity and batch counted in episodes (SPEC §3)."""
    t_limit = cfg.env.t_limit
    capacity = cfg.algo.buffer_episodes * t_limit
    if algo.recurrent:
        sampler = SliceSampler(
            slice_len=t_limit,
            traj_key=("collector", "traj_ids"),
            strict_length=False,  # successful episodes are shorter than t_limit
            output_layout="batch_time",  # [32, t_limit] with ("collector", "mask")
            # Episode bounds computed once per extend (which clears the cache), not at
            # every sample: the same slices, ~0.25 ms less per update.
            cache_values=True,
        )
    else:
        sampler = RandomSampler()
    # TensorDictReplayBuffer, not ReplayBuffer: only it writes the sampler's info (the
    # padding mask of short episodes) into the sampled batch.
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(capacity, device=device),
        sampler=sampler,
        batch_size=cfg.algo.batch_episodes * t_limit,
    )


def make_collector(env: EnvBase, policy, frames_per_batch: int, n_batches: int, device):
    """A collector whose every batch is fresh, whole episodes (it resets each iteration)."""
    return Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=max(n_batches, 1) * frames_per_batch,
        reset_at_each_iter=True,
        device=device,
        auto_register_policy_transforms=False,  # with_transforms() already added them
    )


def make_learner(cfg, algo: Algorithm, actor, device) -> tuple[Any, Any, Any]:
    """(loss module, target-network updater, optimizer); all None for a non-learner."""
    if not algo.learns:
        return None, None, None
    loss_module = algo.make_loss(actor).to(device)
    target_updater = None if algo.on_policy else algo.make_target_updater(loss_module)
    optimizer = torch.optim.Adam(loss_module.parameters(), lr=cfg.algo.lr)
    return loss_module, target_updater, optimizer


def buffer_snapshot(buffer: ReplayBuffer | None) -> dict[str, Any] | None:
    """The filled part of the buffer and its write cursor (state_dict() would save the
    whole preallocated storage: hundreds of MB for a mostly empty buffer), as tensors and
    plain types: a checkpoint must load with `torch.load(weights_only=True)`, which runs
    nothing from the file (a pickled TensorDict needs allowlisted classes instead)."""
    if buffer is None or len(buffer) == 0:
        return None
    data = buffer.storage[: len(buffer)].clone()
    return {"data": plain_tensordict(data), "writer": buffer.writer.state_dict()}


def buffer_restore(buffer: ReplayBuffer | None, snapshot: dict[str, Any] | None) -> None:
    if buffer is not None and snapshot is not None:
        buffer.extend(tensordict_from_plain(snapshot["data"]))
        buffer.writer.load_state_dict(snapshot["writer"])


def plain_tensordict(data: TensorDictBase) -> dict[str, Any]:
    """`data` as nested dicts of tensors in its key order, with every level's batch size
    (`to_dict` drops the nested ones, e.g. the agents' [B, n]); inverted by
    `tensordict_from_plain`."""
    fields = {
        key: plain_tensordict(value) if is_tensor_collection(value) else value
        for key, value in data.items()
    }
    return {"batch_size": list(data.batch_size), "fields": fields}


def tensordict_from_plain(plain: dict[str, Any]) -> TensorDict:
    data = TensorDict({}, batch_size=plain["batch_size"])
    for key, value in plain["fields"].items():
        data.set(key, tensordict_from_plain(value) if isinstance(value, dict) else value)
    return data


def epsilon_at(frames: int, cfg) -> float:
    if not isinstance(cfg.algo, LearnerConfig):  # non-learning entries do not explore
        return math.nan
    fraction = min(frames / max(cfg.budget.eps_anneal_frames, 1), 1.0)
    return cfg.algo.eps_init + fraction * (cfg.algo.eps_min - cfg.algo.eps_init)


def sample_batch(algo: Algorithm, buffer, cfg) -> TensorDictBase:
    """One batch of 32 episodes' worth of data, as the loss reads it (timed on its own
    by benchmarks.perf.train_throughput)."""
    batch = buffer.sample()
    if algo.recurrent and batch.ndim == 1:  # full slices come back flat: [32 * T]
        batch = batch.reshape(cfg.algo.batch_episodes, -1)
    return batch


def sample_tensors(algo: Algorithm, buffer, cfg) -> Batch:
    """`sample_batch` as the plain tensors the loss reads (`algos.losses.batch_tensors`)."""
    return batch_tensors(sample_batch(algo, buffer, cfg), algo)


def one_seed(batch: Batch) -> Batch:
    """A batch as a stacked update of S = 1 seed reads it: a leading seed axis of 1."""
    return {key: value.unsqueeze(0) for key, value in batch.items()}


def update(algo: Algorithm, buffer, stack: StackedUpdate, cfg) -> float:
    """One seed's gradient step (`stack` over S = 1 seed: loss, backward, clip, Adam,
    target rule) on a batch of 32 episodes' worth of data from `buffer`; its loss. The
    training loop does the same per update, with each seed's batch."""
    return stack.step(one_seed(sample_tensors(algo, buffer, cfg)))[0]
