"""A cell's counters: where its run stands at a batch boundary."""

from __future__ import annotations

import dataclasses
from typing import Any


@dataclasses.dataclass
class Counters:
    """Where a cell's run stands at a batch boundary: what a checkpoint saves (as a dict)
    and a resume restores, so these fields are all a run carries from batch to batch
    besides networks, optimizer, buffer and random generators."""

    batches: int = 0
    """Batches collected."""
    frames: int = 0
    """Env frames collected (batches x num_envs x t_limit)."""
    episodes: int = 0
    """Episodes collected."""
    updates: int = 0
    """Gradient updates made."""
    wall_time_s: float = 0.0
    """Collection and update time so far (not evaluation)."""
    update_credit: float = 0.0
    """Fraction of a gradient update earned but not yet made (updates_per_episode)."""
    next_eval: int = 0
    """Frame at or after which the next evaluation runs."""
    eval_rows: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    """eval.csv so far."""
    train_rows: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    """train.csv so far."""
    best_key: list[float] | None = None
    """(targets found, reward) of the best evaluation so far: which policy best_policy.pt holds."""
