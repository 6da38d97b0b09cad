"""The memory a run will need, estimated from its config before anything is allocated.

A config can be valid field by field and still take the machine down: 500 UAVs hold
500 observations of 2,500 values each per frame (5 MB), and a run keeps thousands of
frames at once (a collected batch, an evaluation rollout, the replay buffer), so it was
killed by the out-of-memory killer at 23.7 GB after a minute. `check_memory` refuses such
a config at once, naming the fields that drive the estimate.

The estimate counts the per-frame tensors that dominate (observations, next
observations, the global state, per-UAV keys, GRU hidden states) times the frames
each part holds at its peak, with the copies TorchRL makes there, calibrated on measured
peak resident memory (README "Bad input"): an evaluation rollout holds its steps as a
list and then stacked (x2, each with next), a collected batch lives in the collector's
buffer, its output and the replay selection (x3, each with next). The replay buffer is
counted only as far as the run can fill it: its storage is allocated lazily and pages
become resident as they are written.

Two realism axes add memory that grows with a field rather than with frames: the
comms ring buffer (`envs.realism.empty_mailbox`, comm_delay + 1 slots of every UAV's
reading and links, in every env; comm_delay=3000000 was estimated at 1.1 GiB and
peaked at 10.7 GB before it was counted) and the obstacle terms (`[B, n, K]`
distances and pushes to every one of K discs, every step).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from conf.checks import ConfigValueError

FLOAT_BYTES = 4
BASE_BYTES = 1100 * 2**20
"""Python, torch, torchrl, Hydra and the networks: the measured peak of a 3-UAV smoke run."""
EVAL_COPIES = 4  # steps listed then stacked, observation and next observation each
COLLECT_COPIES = 6  # collector buffer, its output, the replay selection; obs and next each
PAIRWISE_TEMPORARIES = 12  # [B, n, n] distances, offsets (x2), masks of the repulsion
SAMPLE_COPIES = 4  # a sampled batch and the loss's views of it, obs and next obs
# The world's ring buffer, the copy post_readings writes each step, and a partial reset's
# index_copy: 16 envs with comm_delay=200000 peaked at 2.2 buffers over plain steps.
RING_COPIES = 3
# [B, n, K] offsets (x2), distances, directions (x2), weights...: 200 envs x 3 UAVs x
# 10000 discs measured 201 MiB above the reset's peak, against 275 MiB counted.
OBSTACLE_TEMPORARIES = 12


class ResourceError(ConfigValueError):
    """A config whose run would need more memory than the machine has."""


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes per part of a run at its peak, each part named by the fields that drive it."""

    frame_bytes: int
    obs_dim: int
    parts: dict[str, int]

    @property
    def total(self) -> int:
        return sum(self.parts.values())


def gib(n_bytes: float) -> str:
    return f"{n_bytes / 2**30:.1f} GiB" if n_bytes >= 2**30 else f"{n_bytes / 2**20:.0f} MiB"


def collection_envs(cfg: Any) -> int:
    """Envs a batch collects side by side: `budget.num_envs`, or for an on-policy learner
    (SPEC §10) the most envs, up to its `algo.num_envs`, whose episodes divide the
    evaluation interval (`budget.eval_every / env.t_limit` episodes) and fit the budget.

    Evaluations fall on batch boundaries, so this evaluates an on-policy learner at
    exactly the frames every other learner is evaluated at (the report refuses to pool
    runs of other schedules): 80 envs at the default budget (eval every 4,000 frames), 200
    at `budget=paper` (every 50,000), 16 at `budget=smoke`."""
    if not hasattr(cfg.algo, "num_envs"):
        return cfg.budget.num_envs
    t_limit = cfg.env.t_limit
    interval = max(cfg.budget.eval_every // t_limit, 1)
    most = max(min(cfg.algo.num_envs, interval, cfg.budget.total_frames // t_limit), 1)
    return next(envs for envs in range(most, 0, -1) if interval % envs == 0)


def estimate_memory(cfg: Any, copies: int = 1) -> MemoryEstimate:
    """The peak memory of `copies` runs of `cfg` (a `TrainConfig`) side by side."""
    from envs.dynamics import observation_dim  # torch only when a config is checked

    env, budget, algo = cfg.env, cfg.budget, cfg.algo
    n, t_limit = env.n_uavs, env.t_limit
    n_targets = len(env.load_targets()[0])
    obs_dim = observation_dim(env, n_targets)
    hidden = getattr(algo, "rnn_hidden", 0)
    # Per frame: observation + per-UAV keys (action, rewards, flags, action values) +
    # recurrent hidden state + global state; "next" copies are counted by the *_COPIES.
    per_frame = n * (obs_dim + 8 + hidden) + 4 * n + 3 * n_targets
    frame_bytes = FLOAT_BYTES * per_frame
    evaluated = max(budget.eval_episodes, getattr(budget, "absolute_episodes", 0))
    collected = collection_envs(cfg)
    envs_field = "algo.num_envs" if hasattr(algo, "num_envs") else "budget.num_envs"
    parts = {
        f"evaluation (max(budget.eval_episodes, budget.absolute_episodes)={evaluated} x "
        f"env.t_limit={t_limit} frames)": EVAL_COPIES * evaluated * t_limit * frame_bytes,
        f"collection ({envs_field}={collected} x env.t_limit={t_limit} frames)": (
            COLLECT_COPIES * collected * t_limit * frame_bytes
        ),
        f"pairwise terms ({envs_field} x env.n_uavs={n} squared)": (
            PAIRWISE_TEMPORARIES * FLOAT_BYTES * max(collected, evaluated) * n * n
        ),
    }
    parts.update(_realism_parts(env, budget, evaluated))
    if hasattr(algo, "buffer_episodes"):
        stored = min(algo.buffer_episodes * t_limit, budget.total_frames)
        label = f"replay buffer (min(algo.buffer_episodes x env.t_limit, budget.total_frames) = {stored} frames)"
        sampled = algo.batch_episodes * t_limit
        parts[label] = 2 * stored * frame_bytes
        parts[f"sampled batches (algo.batch_episodes={algo.batch_episodes} episodes)"] = (
            SAMPLE_COPIES * sampled * frame_bytes
        )
    parts = {label: copies * size for label, size in parts.items()}
    if copies > 1:
        parts = {f"{label} x {copies} seeds": size for label, size in parts.items()}
    parts["interpreter and libraries"] = BASE_BYTES
    return MemoryEstimate(frame_bytes=frame_bytes, obs_dim=obs_dim, parts=parts)


def _realism_parts(env: Any, budget: Any, evaluated: int) -> dict[str, int]:
    """The comms ring buffers of every env a run builds (training, evaluation, absolute
    metric: all alive at its end) and the per-step obstacle terms of the largest one."""
    from envs import realism

    n, parts = env.n_uavs, {}
    if realism.teammate_blocks(env):
        # One slot: n readings of READING_SIZE floats, an n x n bool matrix of links.
        slot = n * (realism.READING_SIZE * FLOAT_BYTES + n)
        envs = budget.num_envs + budget.eval_episodes + getattr(budget, "absolute_episodes", 0)
        label = (
            f"comms ring buffers (env.comm_delay+1={env.comm_delay + 1} slots x "
            f"{envs} envs of budget.num_envs, budget.eval_episodes and budget.absolute_episodes)"
        )
        parts[label] = RING_COPIES * envs * (env.comm_delay + 1) * slot
    discs = realism.load_obstacles(env)
    if discs is not None:
        label = f"obstacle terms (env.obstacles_file: {len(discs)} discs x env.n_uavs x envs)"
        envs = max(budget.num_envs, evaluated)
        parts[label] = OBSTACLE_TEMPORARIES * FLOAT_BYTES * envs * n * len(discs)
    return parts


def available_memory(device: str = "cpu") -> int | None:
    """Bytes this process can still use: free GPU memory on CUDA; on CPU the kernel's
    MemAvailable, capped by a cgroup v2 limit; None when the platform does not say."""
    if str(device).startswith("cuda"):
        import torch

        if torch.cuda.is_available():
            return torch.cuda.mem_get_info(torch.device(device))[0]
        return None
    found = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        try:
            found = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            found = None
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text())
        if limit != "max":
            room = int(limit) - used
            found = room if found is None else min(found, room)
    except (OSError, ValueError):
        pass
    return found


def check_memory(cfg: Any, copies: int = 1, available: int | None = None) -> MemoryEstimate:
    """Raise `ResourceError` if `copies` runs of `cfg` would need more memory than is
    available (`available_memory` by default); return the estimate otherwise."""
    estimate = estimate_memory(cfg, copies)
    room = available_memory(cfg.device) if available is None else available
    # On CUDA the frames live on the GPU; the interpreter stays in host memory.
    needed = estimate.total - (BASE_BYTES if str(cfg.device).startswith("cuda") else 0)
    if room is None or needed <= room:
        return estimate
    parts = ", ".join(f"{label} {gib(size)}" for label, size in estimate.parts.items())
    per_frame = (
        f"one frame holds env.n_uavs={cfg.env.n_uavs} observations of {estimate.obs_dim} "
        f"values ({gib(estimate.frame_bytes)})"
    )
    raise ResourceError(
        f"the run would need about {gib(estimate.total)} of memory but {cfg.device} has "
        f"{gib(room)} available: {per_frame}; {parts}. Reduce env.n_uavs, budget.num_envs, "
        "budget.eval_episodes, budget.absolute_episodes, algo.buffer_episodes, env.comm_delay "
        "or the discs of env.obstacles_file, or use env.obs=local (observations of 5 values, "
        "no comms ring buffer)"
        + (f", or train fewer than {copies} seeds at once" if copies > 1 else "")
    )
