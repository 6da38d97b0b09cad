"""Structured (typed) configuration, registered in Hydra's ConfigStore.

The YAML files beside this module only choose values; their types and the set of
allowed keys come from these dataclasses, so `algo.lrr=1` or `env.n_uavs=three` fails
before anything runs, naming the key.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from conf.algo_base import AlgoConfig
from conf.checks import (
    ConfigValueError,
    Rule,
    check_fields,
    check_writable,
    nonnegative_int,
    one_of,
    positive_int,
    refuse,
)
from conf.run_identity import folder_variant
from conf.scenario_label import check_env_name
from envs.config import NAME_PATTERN, ConfigError, EnvConfig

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
    absolute_episodes: int = 200
    """Greedy episodes on which a run re-evaluates its best policy at its end (Gorsane et
    al.'s absolute metric, 10x eval_episodes; in summary.json); 0 = not measured."""

    RULES: ClassVar[dict[str, Rule]] = {
        "name": Rule("str"),
        "total_frames": positive_int(),
        "num_envs": positive_int(),
        "eval_every": positive_int(),
        "eval_episodes": positive_int(),
        "eps_anneal_frames": nonnegative_int(),
        "learning_starts": nonnegative_int(),
        "checkpoint_every": nonnegative_int(),
        "absolute_episodes": nonnegative_int(),
    }

    def validate(self) -> None:
        check_fields(self, "budget", self.RULES)
        _check_folder_name("budget.name", self.name)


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


STACK_UPDATES = ("auto", "vmap", "loop")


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
    compile_update: bool = False
    """Compile each update's loss (forward and backward; clipping and Adam stay eager)
    with torch.compile. Pays for DQN and Double DQN, not for Dueling DQN or the recurrent
    learners (README, "Where else compiling pays"); not bit-identical, so a result key."""
    stack_update: str = "auto"
    """How seeds side by side share one update: vmap (one vmapped call) | loop (each seed's
    loss in turn, one backward; the same maths, floats may differ in the last bits) | auto
    (loop where the first update shows it bitwise equal to vmap and taking at most 0.8 of its
    time, algos.training.stacked.LOOP_MARGIN; else vmap)."""
    seeds: list[int] = field(default_factory=list)
    """Train these seeds side by side in this job (one update, see stack_update), each in its own
    seed<s> folder beside the job's, as single runs would write them; empty: just `seed`."""

    RULES: ClassVar[dict[str, Rule]] = {
        "seed": nonnegative_int(),
        "device": Rule("str"),
        "out_dir": Rule("str"),
        "threads": nonnegative_int(),
        "progress": Rule("bool"),
        "overwrite": Rule("bool"),
        "compile_env": Rule("bool"),
        "compile_update": Rule("bool"),
        "seeds": Rule("int_list", low=0),
        "stack_update": one_of(*STACK_UPDATES),
    }

    def validate(self) -> None:
        """Every field of every section; errors name the field (e.g. budget.total_frames)."""
        check_fields(self, "", self.RULES)
        if not self.out_dir.strip() or Path(self.out_dir).expanduser().resolve() == Path("/"):
            raise ConfigValueError(
                f"out_dir must name a folder other than the filesystem root, got {self.out_dir!r}"
            )
        if len(set(self.seeds)) != len(self.seeds):
            raise ConfigValueError(
                f"seeds must not repeat a seed (each seed is one run folder), got {self.seeds}"
            )
        if self.seeds and self.seed not in self.seeds:
            raise ConfigValueError(
                f"seed must be one of seeds={self.seeds} when seeds is given (it names the "
                f"job's folder), got seed={self.seed}"
            )
        if self.compile_update and (why := self.algo.UPDATE_NOT_COMPILED):
            raise ConfigValueError(
                f"compile_update=true is for the feed-forward learners; algo={self.algo.name} "
                f"{why}: leave compile_update=false"
            )
        try:
            self.env.validate()
        except ConfigError as error:  # EnvConfig names its fields bare: say whose they are
            raise ConfigError(_qualified("env", str(error), EnvConfig)) from error
        self.algo.validate()
        _check_folder_name("algo.name", self.algo.name)
        self.budget.validate()
        self.logger.validate()

    def input_files(self) -> dict[str, str]:
        """{dotted key: path} of every file the config names (their contents are part of
        the run's identity, `conf.run_identity.input_digests`)."""
        named = {f"env.{name}": self.env.file_path(name) for name in self.env.FILE_FIELDS}
        return {key: str(path) for key, path in named.items() if path is not None}


def _qualified(section: str, message: str, config_class: type) -> str:
    """ "n_uavs must be ..." -> "env.n_uavs must be ..." when it starts with a field name."""
    first = message.split(" ", 1)[0]
    known = {f.name for f in dataclasses.fields(config_class)}
    return f"{section}.{message}" if first in known else message


def _check_folder_name(label: str, value: str) -> None:
    """A label that becomes a folder name: no separators, no '..', nothing empty."""
    if not NAME_PATTERN.fullmatch(value):
        raise ConfigValueError(
            f"{label} must be a non-empty string of letters, digits, '_' and '-' (it becomes "
            f"a folder name), got {value!r}"
        )


def register_configs(algorithms: Mapping[str, type]) -> None:
    """Schemas for every group; one `<name>_schema` per entry of `algorithms` (the registry,
    `algos.registry.ALGORITHMS`, passed in by the entry points: conf/ imports nothing
    above it), typed by its class's `config_class`."""
    store = ConfigStore.instance()
    store.store(name="train_schema", node=TrainConfig)
    store.store(group="env", name="env_schema", node=EnvConfig)
    for name, algo in algorithms.items():
        store.store(group="algo", name=f"{name}_schema", node=algo.config_class(name=name))
    store.store(group="budget", name="budget_schema", node=BudgetConfig)
    store.store(group="logger", name="logger_schema", node=LoggerConfig)
    if not OmegaConf.has_resolver("variant"):
        OmegaConf.register_new_resolver("variant", folder_variant)
    if not OmegaConf.has_resolver("checked"):
        OmegaConf.register_new_resolver("checked", check_before_folders)


def check_before_folders(*, _root_: DictConfig) -> str:
    """`${checked:}` in conf/config.yaml's run and sweep folders: validate the whole task
    config (every field, the memory estimate) when Hydra first resolves the job's folder,
    which is before it creates any folder. Resolves to ""; a refused config ends the
    program (`conf.checks.refuse`) so `out_dir=` or `env.name=../x` leaves nothing behind."""
    from conf.resources import check_memory
    from envs.realism_hooks import check_input_files

    task = OmegaConf.masked_copy(_root_, [key for key in _root_ if key != "hydra"])
    try:
        typed = TrainConfig(**OmegaConf.to_object(task))  # sections are typed already
        typed.validate()
        check_input_files(typed.env)  # the files it names, read and checked as the env will
        check_writable("out_dir", typed.out_dir)  # Hydra's mkdir would end in a traceback
        check_env_name(OmegaConf.to_container(task, resolve=True), _root_.hydra.overrides.task)
        check_memory(typed, copies=max(len(typed.seeds), 1))
    except (ConfigError, ConfigValueError) as error:
        refuse(error)
    return ""
