"""What a tuning study is, so that one study file is one experiment (benchmarks.tune).

A study's trials are comparable only if they trained the same thing but for the searched
values: a `budget=smoke` trial beside 16 `tune`-budget ones would become `best_trial` by
luck or by budget, and `--adopt` would promote it. So a study's identity is its whole
trial config, composed as the sweep composes it (`conf/tune.yaml` with the learner, the
scenario, the space and every override): the result keys of the config a trial records
(`conf.run_identity.result_config`, the contents of the files it names included) minus
the searched keys, plus the tuning seeds and the space's contents. The trial count is not
part of it: more trials extend the same experiment.

A new study records its identity (`IDENTITY`, a study user attribute); a study recorded
before it existed (every committed one) is taken to be what the sweep composes today with
no override but its name's fixed `algo.*` ones and its recorded space: `make tune` passed
none, and the committed confirmations record the `tune` budget (`protocol`). `guard`
refuses, before anything is written, a study of another identity (naming the keys), and
any run that would write into an exported study without `--resume <study>`: an exported
study is a committed result, and only a command that says so may extend it.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import optuna
from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from omegaconf import OmegaConf, open_dict

from algos.registry import ALGORITHMS
from benchmarks import tune_space
from conf.run_identity import result_config, run_record
from conf.schema import register_configs

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
IDENTITY = "identity"
"""The study user attribute that holds its identity (a flat {key: value} mapping)."""
LEGACY_SPACE = "narrow"
"""The space of a study that predates the `space` record: the committed search studies."""
CUSTOM_KEYS = ("algo.target_update", "algo.hard_update_interval", "algo.tau")
"""Searched by `benchmarks.tune_space.target_update_space`, not by the space file."""
SHOWN_DIFFERENCES = 6


class StudyRefused(ValueError):
    """A tune whose study would not be one experiment, or would rewrite an exported one."""


def trial_identity(algo: str, scenario: str, space: str, overrides: Sequence[str]) -> dict:
    """The flat identity of a study of `algo` on `scenario` in `space` with `overrides`."""
    register_configs(ALGORITHMS)
    chosen = [f"algo={algo}", f"env={scenario}", f"tune_space={space}", *overrides]
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose("tune", overrides=chosen, return_hydra_config=True)
    except HydraException as error:  # before any trial, as the sweep would refuse it
        cause = f" ({error.__cause__})" if error.__cause__ else ""
        raise StudyRefused(" ".join(f"{error}{cause}".split())) from None
    params = OmegaConf.to_container(cfg.hydra.sweeper.params)
    with open_dict(cfg):
        del cfg["hydra"]
    seeds = list(cfg.seeds)  # a presentation key of one run, not of a study
    searched = {*params, *CUSTOM_KEYS}
    trial = {k: v for k, v in result_config(run_record(OmegaConf.to_object(cfg))).items()}
    identity: dict[str, Any] = {k: v for k, v in trial.items() if k not in searched}
    identity |= {"scenario": scenario, "seeds": seeds, "space.name": space}
    identity |= {f"space.{key}": value for key, value in sorted(params.items())}
    identity["space.hard_update_interval"] = list(tune_space.HARD_INTERVALS)
    identity["space.tau"] = list(tune_space.TAU_RANGE)
    return json.loads(json.dumps(identity, default=str))  # what a user attribute stores


def digest(identity: dict) -> str:
    """12 hex digits naming an identity (in `<study>_best.yaml`)."""
    canonical = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:12]


def fixed_overrides(name: str) -> list[str]:
    """A study name's fixed `algo.*` overrides: `podqn@front_end=linear` -> [algo.front_end=linear]."""
    fixed = name.partition("@")[2]
    return [f"algo.{part}" for part in fixed.split(",")] if fixed else []


def study_identity(study: optuna.Study, scenario: str) -> dict:
    """A study's recorded identity, or a pre-identity study's (module docstring)."""
    recorded = study.user_attrs.get(IDENTITY)
    if recorded is not None:
        return recorded
    space = study.user_attrs.get("space", LEGACY_SPACE)
    name = study.study_name
    return trial_identity(name.split("@", 1)[0], scenario, space, fixed_overrides(name))


def differences(recorded: dict, wanted: dict) -> list[str]:
    """`key: study <value>, asked <value>` for every key whose value differs."""
    missing = "<absent>"
    return [
        f"{key}: study {recorded.get(key, missing)!r}, asked {wanted.get(key, missing)!r}"
        for key in sorted(set(recorded) | set(wanted), key=lambda k: (k != "space.name", k))
        if recorded.get(key, missing) != wanted.get(key, missing)
    ]


def storage_url(out: Path, name: str) -> str:
    return f"sqlite:///{out / f'{name}.db'}"


def load_study(out: Path, name: str) -> optuna.Study | None:
    """The study `name` under `out` (None if there is none yet)."""
    if not (out / f"{name}.db").is_file():
        return None
    return optuna.load_study(study_name=name, storage=storage_url(out, name))


def copy_study(source: Path, target: Path) -> None:
    """Copy a sqlite study file through sqlite's backup API: a consistent copy even while
    a sweep writes to the source (a plain file copy could catch it mid-transaction)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(target.name + ".partial")
    partial.unlink(missing_ok=True)
    reader, writer = sqlite3.connect(source), sqlite3.connect(partial)
    try:
        reader.backup(writer)
    finally:
        reader.close()
        writer.close()
    partial.replace(target)  # atomic: a reader sees the old copy or the whole new one


def restore_committed(out: Path, name: str, export_dir: Path) -> bool:
    """With no study under `out`, start from the exported one (a fresh clone continues
    the committed study instead of starting another that its export would overwrite)."""
    committed = export_dir / f"{name}.db"
    if (out / f"{name}.db").is_file() or not committed.is_file():
        return False
    copy_study(committed, out / f"{name}.db")
    return True


def guard(
    name: str, scenario: str, out: Path, export_dir: Path, wanted: dict | None,
    resume: str | None,
) -> None:  # fmt: skip
    """Refuse (`StudyRefused`) before anything is written: an exported study without
    `--resume <name>`, a `--resume` of nothing or of another study, and a study under
    `out` or `export_dir` whose identity is not `wanted` (None, as `--snapshot` runs
    nothing: the study under `out` must be the exported one)."""
    label = f"{scenario}/{name}"
    exported, local = load_study(export_dir, name), load_study(out, name)
    if resume is not None and resume != name:
        raise StudyRefused(f"--resume {resume}: this command's study is {label} (--resume {name})")
    if resume is not None and exported is None and local is None:
        raise StudyRefused(f"--resume {name}: no study {name} under {out} or {export_dir}")
    if exported is not None and resume is None:
        raise StudyRefused(
            f"{label}: {export_dir / name}.db is an exported study, which only --resume {name} "
            "extends (with its own config); start another with --out and --export elsewhere"
        )
    if wanted is None and local is not None and exported is not None:
        wanted = study_identity(exported, scenario)
    for folder, study in ((out, local), (export_dir, exported)):
        if study is not None and wanted is not None:
            check(study, scenario, wanted, folder)


def check(study: optuna.Study, scenario: str, wanted: dict, folder: Path) -> None:
    """Refuse (`StudyRefused`, naming the keys) a study whose identity is not `wanted`."""
    found = differences(study_identity(study, scenario), wanted)
    if not found:
        return
    shown = "; ".join(found[:SHOWN_DIFFERENCES])
    more = f"; {len(found) - SHOWN_DIFFERENCES} more" if len(found) > SHOWN_DIFFERENCES else ""
    raise StudyRefused(
        f"{scenario}/{study.study_name}: the study at {folder / study.study_name}.db was run "
        f"with another config ({shown}{more}); continue it with its own config and space, "
        "or start another with --out and --export elsewhere"
    )
