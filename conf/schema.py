"""Structured (typed) configuration, registered in Hydra's ConfigStore.

The YAML files beside this module only choose values; their types and the set of
allowed keys come from these dataclasses, so `algo.lrr=1` or `env.n_uavs=three` fails
before anything runs, naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from algos.base import AlgoConfig
from conf.checks import (
    Rule,
    check_fields,
    nonnegative_int,
    one_of,
    positive_int,
)
from conf.run_identity import folder_variant
from envs.config import EnvConfig

LOGGERS = ("csv", "wandb", "tensorboard")
WANDB_MODES = ("offline", "online")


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
    checkpoint_every: int = 0
    """Frames between checkpoints; 0 = at every evaluation."""

    RULES: ClassVar[dict[str, Rule]] = {
        "name": Rule("str"),
        "total_frames": positive_int(),
        "num_envs": positive_int(),
        "eval_every": positive_int(),
        "eval_episodes": positive_int(),
        "eps_anneal_frames": nonnegative_int(),
        "learning_starts": nonnegative_int(),
        "checkpoint_every": nonnegative_int(),
    }

    def validate(self) -> None:
        check_fields(self, "budget", self.RULES)


@dataclass
class LoggerConfig:
    """Where training scalars go besides the run folder's CSV files (always written)."""

    name: str = "csv"
    """csv | wandb | tensorboard."""
    project: str = "uav-search-bench"
    """wandb project name."""
    wandb_mode: str = "offline"
    """wandb mode: offline (default, no account needed) | online."""

    RULES: ClassVar[dict[str, Rule]] = {
        "name": one_of(*LOGGERS),
        "project": Rule("str"),
        "wandb_mode": one_of(*WANDB_MODES),
    }

    def validate(self) -> None:
        check_fields(self, "logger", self.RULES)


@dataclass
class TrainConfig:
    """One cell of the benchmark: an algorithm on an env for a budget and a seed."""

    env: EnvConfig = MISSING
    algo: AlgoConfig = MISSING
    budget: BudgetConfig = MISSING
    logger: LoggerConfig = MISSING
    seed: int = 0
    """Seed of the run: networks, exploration, replay sampling and the training env."""
    device: str = "cpu"
    """cpu | cuda | cuda:N (cuda fails clearly when absent)."""
    out_dir: str = "runs"
    """Root of all run folders: <out_dir>/<budget>/<scenario>/<algo>/n<n_uavs>/seed<seed>/."""
    threads: int = 0
    """torch intra-op threads; 0 keeps torch's default (use 1 per parallel job)."""
    progress: bool = True
    """Show a tqdm progress bar."""
    overwrite: bool = False
    """Replace a run folder recorded with another config: the old one is moved aside, not deleted."""
    compile_env: bool = False
    """Compile the env's step_and_maybe_reset with torch.compile (TorchRL's
    `EnvBase.compile`) for collection and evaluation. Not bit-identical to eager (floats
    differ in the last bits), so it is a result key: see README, "Compiled env"."""
    seeds: list[int] = field(default_factory=list)
    """Train these seeds side by side in this job (one vmapped update), each in its own
    seed<s> folder beside the job's, as single runs would write them; empty: just `seed`."""

    RULES: ClassVar[dict[str, Rule]] = {
        "seed": nonnegative_int(),
        "device": Rule("str"),
        "out_dir": Rule("str"),
        "threads": nonnegative_int(),
        "progress": Rule("bool"),
        "overwrite": Rule("bool"),
        "compile_env": Rule("bool"),
        "seeds": Rule("int_list", low=0),
    }

    def validate(self) -> None:
        """Every field of every section; errors name the field (e.g. budget.total_frames)."""
        check_fields(self, "", self.RULES)
        self.env.validate()
        self.algo.validate()
        self.budget.validate()
        self.logger.validate()


def register_configs() -> None:
    """Schemas for every group; one `<name>_schema` per registry entry, typed by its class."""
    from algos.registry import ALGORITHMS

    store = ConfigStore.instance()
    store.store(name="train_schema", node=TrainConfig)
    store.store(group="env", name="env_schema", node=EnvConfig)
    for name, algo in ALGORITHMS.items():
        store.store(group="algo", name=f"{name}_schema", node=algo.config_class(name=name))
    store.store(group="budget", name="budget_schema", node=BudgetConfig)
    store.store(group="logger", name="logger_schema", node=LoggerConfig)
    if not OmegaConf.has_resolver("variant"):
        OmegaConf.register_new_resolver("variant", folder_variant)
