"""Reading a sweep folder: every run's summary and evaluation curve, validated.

A sweep folder (`<out_dir>/<budget>`) holds `<scenario>/<algo>/n<k>/seed<s>/` run
folders, where the scenario and algorithm levels may carry a variant suffix
(`dqn@algo.lr=0.001`; see `conf/run_identity.py`). The run-folder format is the
trainer's (`algos.training.run_folder`); a folder that does not follow it raises
`CorruptRunError` naming the folder and what is wrong. A metric that a run folder
predates reads as NaN, not as corruption; `targets_found` is required. Before runs are
averaged, `check_fingerprints` refuses a cell that mixes configs and `check_budgets` a
sweep that mixes budgets.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from algos.registry import base_name
from algos.training.run_folder import EVAL_COLUMNS, METRICS, RunFolder
from benchmarks.report.run_checks import RecordProblem, check_recorded, env_identity, read_config
from conf.run_identity import ABSENT, flatten
from conf.scenario_label import describe, recorded_label_differences
from envs.config import EnvConfig

REQUIRED_VERSIONS = ("torch", "torchrl", "tensordict")
_NUMBER = (int, float)
SUMMARY_FIELDS: dict[str, type | tuple[type, ...]] = {
    **dict.fromkeys(("status", "scenario", "algo", "budget", "device", "fingerprint"), str),
    **dict.fromkeys(("n_uavs", "seed"), int),
    **dict.fromkeys(("frames", "episodes", "updates", "wall_time_s"), _NUMBER),
    **dict.fromkeys(("final", "best", "versions"), dict),
}


class ReportError(Exception):
    """The report cannot be built; the message says why."""


class CorruptRunError(ReportError):
    """A run folder whose files cannot be read or lack required fields."""

    def __init__(self, run_dir: Path, problem: str) -> None:
        super().__init__(f"corrupt run folder {run_dir}: {problem}")
        self.run_dir = run_dir
        self.problem = problem


REQUIRED_METRICS = ("targets_found",)
REQUIRED_COLUMNS = ("frames", *REQUIRED_METRICS)


@dataclass(frozen=True, order=True)
class RunKey:
    """One run of the sweep grid: scenario and algorithm labels, UAV count, seed."""

    scenario: str
    algo: str
    n_uavs: int
    seed: int

    @property
    def name(self) -> str:
        """The run's folder, relative to the sweep folder."""
        return f"{self.scenario}/{self.algo}/n{self.n_uavs}/seed{self.seed}"

    @property
    def cell(self) -> tuple[str, str, int]:
        """(scenario, algo, n_uavs): the runs of one cell differ only by seed."""
        return (self.scenario, self.algo, self.n_uavs)


@dataclass(frozen=True)
class FinishedRun:
    """A run whose summary.json says finished: its summary and evaluation curve."""

    key: RunKey
    path: Path
    summary: dict[str, Any]
    curve: pd.DataFrame
    config: dict[str, Any] = dataclasses.field(default_factory=dict, compare=False)
    """config.yaml as recorded (checked against the summary's fingerprint)."""


@dataclass(frozen=True)
class PartialRun:
    """A run folder that exists but is not finished (interrupted or still running)."""

    key: RunKey
    path: Path
    reason: str


@dataclass(frozen=True)
class FailedRun:
    """A run the trainer stopped (summary.json status "failed", e.g. a diverged loss)."""

    key: RunKey
    path: Path
    reason: str


def discover_runs(sweep_dir: Path) -> list[FinishedRun | PartialRun | FailedRun]:
    """Every `<scenario>/<algo>/n<k>/seed<s>` folder under `sweep_dir`, loaded.

    Other entries (the report's own files, `.hydra`, folders moved aside by
    `overwrite=true` as `seed0.replaced-<time>`) are ignored.
    """
    if not sweep_dir.is_dir():
        raise ReportError(f"sweep folder {sweep_dir} does not exist or is not a folder")
    runs: list[FinishedRun | PartialRun | FailedRun] = []
    for seed_dir in sorted(sweep_dir.glob("*/*/n*/seed*")):
        scenario, algo, n_name, seed_name = seed_dir.relative_to(sweep_dir).parts
        if not (
            seed_dir.is_dir()
            and re.fullmatch(r"n\d+", n_name)
            and re.fullmatch(r"seed\d+", seed_name)
            and not scenario.startswith(".")
        ):
            continue
        key = RunKey(scenario, algo, int(n_name[1:]), int(seed_name[4:]))
        runs.append(load_run(seed_dir, key))
    return runs


def load_run(run_dir: Path, key: RunKey) -> FinishedRun | PartialRun | FailedRun:
    """Load one run folder; raise `CorruptRunError` if it is unreadable or inconsistent."""
    summary_path = run_dir / "summary.json"
    if not summary_path.is_file():
        started = (run_dir / "eval.csv").is_file() or (run_dir / "checkpoint.pt").is_file()
        reason = "no summary.json (interrupted?)" if started else "no outputs yet"
        return PartialRun(key, run_dir, reason)
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise CorruptRunError(run_dir, f"summary.json is not valid JSON ({error})") from error
    if not isinstance(summary, dict):
        raise CorruptRunError(run_dir, "summary.json is not a JSON object")
    if summary.get("status") == "failed":
        return FailedRun(key, run_dir, str(summary.get("reason", "no reason given")))
    if summary.get("status") != "finished":
        return PartialRun(key, run_dir, f"summary.json status is {summary.get('status')!r}")
    _validate_summary(run_dir, key, summary)
    curve = read_eval_curve(run_dir)
    problem = RunFolder(run_dir).incomplete(summary)
    if problem is not None:
        raise CorruptRunError(
            run_dir,
            f"{problem}: it was cut short after its summary was written, and its score would "
            "be wrong; re-run the cell to repair it (it resumes from its checkpoint)",
        )
    try:
        config = read_config(run_dir)
        check_recorded(config, summary, curve)
    except RecordProblem as error:
        raise CorruptRunError(run_dir, str(error)) from error
    return FinishedRun(key, run_dir, summary, curve, config)


def _is_a(value: object, kind: type | tuple[type, ...]) -> bool:
    """isinstance, except that a bool is not a number."""
    return isinstance(value, kind) and not isinstance(value, bool)


def _validate_summary(run_dir: Path, key: RunKey, summary: dict[str, Any]) -> None:
    """Check keys, types and that the summary describes the folder it sits in."""
    for field, kind in SUMMARY_FIELDS.items():
        if field not in summary:
            raise CorruptRunError(run_dir, f"summary.json lacks required key {field!r}")
        if not _is_a(summary[field], kind):
            raise CorruptRunError(run_dir, f"summary.json {field!r} is {summary[field]!r}")
    for group in ("final", "best"):
        for metric in METRICS:
            value = summary[group].get(metric, math.nan if metric not in REQUIRED_METRICS else None)
            if not _is_a(value, _NUMBER) or not (
                math.isfinite(value) or metric not in REQUIRED_METRICS
            ):
                raise CorruptRunError(run_dir, f"summary.json {group}.{metric} is {value!r}")
    for package in REQUIRED_VERSIONS:
        if not isinstance(summary["versions"].get(package), str):
            raise CorruptRunError(run_dir, f"summary.json versions.{package} is missing")
    found = (summary["scenario"], summary["algo"], summary["n_uavs"], summary["seed"])
    expected = (base_name(key.scenario), base_name(key.algo), key.n_uavs, key.seed)
    if found != expected:
        described = "{}/{}/n{}/seed{}".format(*found)
        raise CorruptRunError(run_dir, f"summary.json describes run {described}, not {key.name}")


def read_eval_curve(run_dir: Path) -> pd.DataFrame:
    """eval.csv as a numeric frame sorted by frames (a re-evaluated frame keeps its last row)."""
    path = run_dir / "eval.csv"
    if not path.is_file():
        raise CorruptRunError(run_dir, "summary.json says finished but eval.csv is missing")
    try:
        curve = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as error:
        raise CorruptRunError(run_dir, f"eval.csv cannot be parsed ({error})") from error
    absent = [c for c in REQUIRED_COLUMNS if c not in curve.columns]
    if absent:
        raise CorruptRunError(run_dir, f"eval.csv lacks column(s) {', '.join(absent)}")
    if curve.empty:
        raise CorruptRunError(run_dir, "eval.csv has a header but no rows")
    present = [c for c in EVAL_COLUMNS if c in curve.columns]
    curve = curve[present].apply(pd.to_numeric, errors="coerce")
    bad = curve.isna()
    if bad.to_numpy().any():
        row, column = next((r, c) for r, c in zip(*np.nonzero(bad.to_numpy()), strict=True))
        raise CorruptRunError(
            run_dir, f"eval.csv data row {row + 1}, column {present[column]}: not a number"
        )
    for column in EVAL_COLUMNS:  # metrics added after this run was written read as NaN
        if column not in curve.columns:
            curve[column] = math.nan
    curve = curve[list(EVAL_COLUMNS)].drop_duplicates("frames", keep="last").sort_values("frames")
    return curve.reset_index(drop=True)


def target_count(run: FinishedRun) -> int | None:
    """How many targets the run's env had: the rows of the targets file its config.yaml
    names (the shipped Table 3 when empty). None when the file cannot be read here (a
    path that only existed where the run trained)."""
    try:
        recorded = OmegaConf.load(run.path / "config.yaml").env
        env = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EnvConfig), recorded))
        return len(env.load_targets()[0])
    except (OSError, ValueError, AttributeError) as error:  # ConfigError is a ValueError
        print(f"warning: {run.path}: no target count ({error})", file=sys.stderr)
        return None


def targets_per_scenario(runs: Sequence[FinishedRun]) -> dict[str, int]:
    """Each scenario's number of targets (summary.md's "of N"), where all its runs agree
    and every one could be read."""
    counts: dict[str, set[int | None]] = {}
    for run in runs:
        counts.setdefault(run.key.scenario, set()).add(target_count(run))
    return {s: c.pop() for s, c in counts.items() if len(c) == 1 and None not in c}


# -- checks before runs are averaged together ---------------------------------------------
def check_fingerprints(runs: Sequence[FinishedRun]) -> None:
    """Refuse to average runs of one cell that were trained with different configs."""
    first: dict[tuple[str, str, int], FinishedRun] = {}
    for run in runs:
        seen = first.setdefault(run.key.cell, run)
        if seen.summary["fingerprint"] != run.summary["fingerprint"]:
            raise ReportError(
                f"cell {'/'.join(map(str, run.key.cell))} mixes configs: {seen.path} has "
                f"fingerprint {seen.summary['fingerprint']}, {run.path} has "
                f"{run.summary['fingerprint']}; re-run one of them, or report them apart"
            )


def check_scenarios(runs: Sequence[FinishedRun]) -> None:
    """Refuse a scenario label whose runs have different env configs (any two of its
    cells, not only within one), or whose config is not the one the label names
    (`conf.scenario_label`): one label is one experiment."""
    first: dict[str, tuple[FinishedRun, dict[str, Any]]] = {}
    for run in runs:
        scenario = run.key.scenario
        if differences := recorded_label_differences(run.config, scenario):
            raise ReportError(
                f"{run.path} is filed under the scenario {scenario} but its config.yaml "
                f"differs from what {scenario} names in {describe(differences, scenario)}; "
                "move it to the folder of its own config, or re-run it"
            )
        env = env_identity(run.config)
        seen, seen_env = first.setdefault(scenario, (run, env))
        differing = [
            k
            for k in sorted(set(env) | set(seen_env))
            if env.get(k, ABSENT) != seen_env.get(k, ABSENT)
        ]
        if differing:
            full = flatten(seen.config), flatten(run.config)  # a default left out is shown
            shown = ", ".join(
                f"{k} ({json.dumps(full[0].get(k, ABSENT))} vs {json.dumps(full[1].get(k, ABSENT))})"
                for k in differing[:4]
            )
            raise ReportError(
                f"scenario {scenario} mixes env configs: {seen.path} and {run.path} differ in "
                f"{shown}; one label is one experiment: report them apart or re-run one"
            )


def budget_of(run: FinishedRun) -> tuple[int, tuple[int, ...]]:
    """What a run's budget was, whatever its label: frames collected and when it was
    evaluated (the evaluation schedule decides which evaluations the score averages)."""
    return int(run.summary["frames"]), tuple(int(f) for f in run.curve["frames"])


def _schedule(frames: tuple[int, ...]) -> str:
    shown = ", ".join(map(str, frames[:4]))
    return f"[{shown}{', ...' if len(frames) > 4 else ''}] ({len(frames)} evaluations)"


def check_budgets(runs: Sequence[FinishedRun]) -> None:
    """Refuse runs of different budgets in one report: frames and evaluation schedule are
    compared, not the budget's label (`budget.name` is a label, `budget=tune
    budget.name=smoke` is still 40,000 frames)."""
    seen: dict[tuple[int, tuple[int, ...]], FinishedRun] = {}
    for run in runs:
        seen.setdefault(budget_of(run), run)
    if len(seen) > 1:
        listed = "; ".join(
            f"{run.path} collected {frames} frames, evaluated at {_schedule(schedule)}"
            for (frames, schedule), run in list(seen.items())[:3]
        )
        raise ReportError(
            f"the sweep mixes {len(seen)} budgets: {listed}. Report them apart (--algos, "
            "--scenarios, --n-uavs, --seeds) or pass --mixed-budgets to put them in one table"
        )
