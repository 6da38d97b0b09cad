"""Structured (typed) configuration, registered in Hydra's ConfigStore.

The YAML files beside this module only choose values; their types and the set of
allowed keys come from these dataclasses, so `algo.lrr=1` or `env.n_uavs=three` fails
before anything runs, naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from algos.base import AlgoConfig
from envs.config import EnvConfig

LOGGERS = ("csv", "wandb", "tensorboard")


@dataclass
class BudgetConfig:
    """How much experience a run gets; identical for every algorithm in a sweep."""

    name: str = "default"
    """Preset name; also the sweep folder name."""
    total_frames: int = 80_000
    """Environment frames (one step of one env) collected in the whole run."""
    num_envs: int = 16
    """Episodes collected in parallel per batch; a batch is num_envs * t_limit frames."""
    eval_every: int = 4_000
    """Frames between greedy evaluations (the first is at frame 0)."""
    eval_episodes: int = 20
    """Greedy episodes per evaluation (paper §5: 20)."""
    eps_anneal_frames: int = 40_000
    """Frames over which epsilon goes linearly from eps_init to eps_min."""
    learning_starts: int = 1_600
    """Frames collected before the first gradient update."""
    updates_per_episode: float = 1.0
    """Gradient updates per collected episode (the update-to-data ratio)."""
    checkpoint_every: int = 0
    """Frames between checkpoints; 0 = at every evaluation."""


@dataclass
class LoggerConfig:
    """Where training scalars go besides the run folder's CSV files (always written)."""

    name: str = "csv"
    """csv | wandb | tensorboard."""
    project: str = "uav-search-bench"
    """wandb project name."""
    wandb_mode: str = "offline"
    """wandb mode: offline (default, no account needed) | online."""


@dataclass
class TrainConfig:
    """One cell of the benchmark: an algorithm on an env for a budget and a seed."""

    defaults: list[Any] = field(
        default_factory=lambda: [
            "_self_",
            {"env": "paper"},
            {"algo": "podqn"},
            {"budget": "default"},
            {"logger": "csv"},
        ]
    )
    env: EnvConfig = MISSING
    algo: AlgoConfig = MISSING
    budget: BudgetConfig = MISSING
    logger: LoggerConfig = MISSING
    seed: int = 0
    """Seed of the run: networks, exploration, replay sampling and the training env."""
    device: str = "cpu"
    """cpu | cuda | cuda:N (cuda fails clearly when absent)."""
    out_dir: str = "runs"
    """Root of all run folders: <out_dir>/<budget>/<algo>/n<n_uavs>/seed<seed>/."""
    threads: int = 0
    """torch intra-op threads; 0 keeps torch's default (use 1 per parallel job)."""
    progress: bool = True
    """Show a tqdm progress bar."""


def register_configs() -> None:
    store = ConfigStore.instance()
    store.store(name="train_schema", node=TrainConfig)
    store.store(group="env", name="env_schema", node=EnvConfig)
    store.store(group="algo", name="algo_schema", node=AlgoConfig)
    store.store(group="budget", name="budget_schema", node=BudgetConfig)
    store.store(group="logger", name="logger_schema", node=LoggerConfig)
