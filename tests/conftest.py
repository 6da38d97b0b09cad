"""Shared fixtures: typed configs composed exactly as the CLI composes them."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from algos.podqn import ablation_overrides
from algos.registry import ALGORITHMS, NON_LEARNERS
from conf.schema import register_configs

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
register_configs(ALGORITHMS)
# Two xdist workers share two cores: more threads per worker only oversubscribes.
torch.set_num_threads(1)


def compose_config(*overrides: str, typed: bool = True):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["progress=false", *overrides])
    return OmegaConf.to_object(cfg) if typed else cfg


def registry_lists() -> tuple[str, ...]:
    """The Makefile's registry lists as command-line variables, from this process's
    registry: each `$(shell python -m algos ...)` they replace imports torch (about 5 s).
    For dry runs whose subject is the rows, not the lists;
    `test_make_ablate_trains_every_variant_and_reports_only_those_rows` checks the
    Makefile's own computation of both against the same registry."""
    return (
        f"ABLATION_OVERRIDES={' '.join(ablation_overrides())}",
        f"ABLATION_ANCHORS={','.join(NON_LEARNERS)}",
    )


def make_dry_run(target: str, *arguments: str) -> subprocess.CompletedProcess:
    """`make -n <target>`: what it would run, without running it (STAMP= : never
    bootstrap the shared virtualenv from a test)."""
    command = ["make", "--no-print-directory", "-n", target, "STAMP=", *arguments]
    return subprocess.run(command, cwd=CONF_DIR.parent, capture_output=True, text=True, timeout=120)


def dry_run_commands(run: subprocess.CompletedProcess) -> list[str]:
    """A dry run's commands, one each: continued lines joined, `&&` chains split, spaces
    normalised."""
    lines = run.stdout.replace("\\\n", " ").splitlines()
    return [" ".join(command.split()) for line in lines for command in line.split("&&")]


def scenario_without_adopted_values() -> str:
    """A scenario with no adopted defaults of its own (conf/hparams_by_scenario/), for the
    tests that adopt into a scratch search path: a committed file would win over theirs."""
    from benchmarks.tune import adopted_defaults

    adopted = {scenario for scenario, _ in adopted_defaults()}
    return next(name for name in ("unknown", "dynamic", "comms", "noisy") if name not in adopted)


@pytest.fixture
def make_config():
    return compose_config
