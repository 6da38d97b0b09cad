"""The run-folder format (`conf.run_format`, shared with the trainer), written from the
BenchMARL venv, where `algos` cannot be imported. A run folder `<sweep>/<scenario>/benchmarl_<algorithm>/n<k>/seed<s>/` holds:

    config.yaml    what was run: env, BenchMARL algorithm, model and experiment configs
    eval.csv       EVAL_COLUMNS, one row per evaluation of our protocol, from frame 0
    train.csv      TRAIN_COLUMNS, one row per BenchMARL iteration (NaN where n/a)
    summary.json   every field `benchmarks.report.sweep_runs` requires, status "finished" last

Every file is written to a temporary sibling and renamed (`conf.run_format`). The
fingerprint is `conf.run_identity.fingerprint` (plain Python, importable anywhere).
"""

from __future__ import annotations

import json
import platform
import tomllib
from importlib import metadata
from pathlib import Path
from typing import Any

import yaml

from conf.run_format import (
    EVAL_COLUMNS,
    TRAIN_COLUMNS,
    RunPaths,
    atomic_write_text,
    summary_metrics,
    write_csv,
)
from conf.run_identity import claim_folder

__all__ = ["RunFolder", "summary_metrics", "versions"]
VERSION_PACKAGES = (
    ("torch", "torch"),
    ("torchrl", "torchrl"),
    ("tensordict", "tensordict"),
    ("benchmarl", "benchmarl"),
    ("uav-search-bench", "uav_search_bench"),
)


PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def versions() -> dict[str, str]:
    """Package versions; this suite's from pyproject.toml (it is not installed here)."""
    found = {"python": platform.python_version()}
    for package, key in VERSION_PACKAGES:
        try:
            found[key] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[key] = "unknown"
    if found["uav_search_bench"] == "unknown" and PYPROJECT.is_file():
        project = tomllib.loads(PYPROJECT.read_text(encoding="utf-8")).get("project", {})
        found["uav_search_bench"] = str(project.get("version", "unknown"))
    return found


class RunFolder(RunPaths):
    def finished_summary(self) -> dict[str, Any] | None:
        if not self.summary.is_file():
            return None
        summary = json.loads(self.summary.read_text(encoding="utf-8"))
        return summary if summary.get("status") == "finished" else None

    def claim(self, config: dict[str, Any], overwrite: bool = False) -> Path | None:
        """Make this folder the home of a run of `config`, as `algos.training.run_folder` does.

        A folder with another config raises `RunConfigMismatch`, or with `overwrite` is
        renamed to `<name>.replaced-<time>` (returned); nothing is ever deleted. A folder
        of the same config that did not finish is started again from scratch (BenchMARL
        runs here write no checkpoint).
        """
        if not self.config.is_file():
            return None
        recorded = yaml.safe_load(self.config.read_text(encoding="utf-8")) or {}
        remedy = (
            "Use another --out, or pass --overwrite to move the old folder aside (it is "
            "renamed, never deleted)."
        )
        return claim_folder(self.path, recorded, config, overwrite, remedy)

    def write_config(self, config: dict[str, Any]) -> None:
        atomic_write_text(self.config, yaml.safe_dump(config, sort_keys=False))

    def write_progress(self, eval_rows: list[dict], train_rows: list[dict]) -> None:
        write_csv(self.eval_csv, EVAL_COLUMNS, eval_rows)
        write_csv(self.train_csv, TRAIN_COLUMNS, train_rows)

    def write_summary(self, summary: dict[str, Any]) -> None:
        atomic_write_text(self.summary, json.dumps(summary, indent=2, sort_keys=True) + "\n")
