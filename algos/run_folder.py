"""One run's output folder: atomic writes, checkpoints, the finished marker.

Layout (read by `benchmarks.report`):
    config.yaml    resolved configuration
    eval.csv       frames,episodes,updates,wall_time_s, then every metric of
                   envs.uav_search.EPISODE_METRICS (one row per evaluation, from frame 0)
    train.csv      frames,updates,loss,epsilon,frames_per_s,updates_per_s
    summary.json   status "finished", final and best metrics, frames, wall time, versions,
                   the machine (CPU, its vector ISA, BLAS), the cell's config fingerprint
    checkpoint.pt  everything needed to resume bit-exactly at a batch boundary
    best_policy.pt learners: the weights at the best evaluation (the summary's "best" row)

A folder belongs to the config recorded in its config.yaml: asking it for another config
(`claim`) fails naming every differing key, unless `overwrite` moves the old folder aside.

Every file is written to a temporary sibling and renamed, so a crash never leaves a
half-written file and never loses what was already finished.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import re
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf

from conf.run_identity import RunConfigMismatch as RunConfigMismatch  # raised by claim()
from conf.run_identity import claim_folder
from envs.uav_search import EPISODE_METRICS

METRICS = EPISODE_METRICS
"""What every evaluation records: the env's own episode statistics (declared once there)."""
EVAL_COLUMNS = ("frames", "episodes", "updates", "wall_time_s", *METRICS)
TRAIN_COLUMNS = ("frames", "updates", "loss", "epsilon", "frames_per_s", "updates_per_s")
LAST_EVALS = 5
"""A run's score (SPEC §7): the mean targets found over its last this-many evaluations."""


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; results are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def write_csv(path: Path, columns: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buffer.getvalue())


def versions() -> dict[str, str]:
    found = {"python": platform.python_version()}
    for package, key in (
        ("torch", "torch"),
        ("torchrl", "torchrl"),
        ("tensordict", "tensordict"),
        ("uav-search-bench", "uav_search_bench"),
    ):
        try:
            found[key] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[key] = "unknown"
    return found


def machine(device: Any = "cpu") -> dict[str, Any]:
    """What can make one fingerprint's numbers differ between machines.

    Seeded runs repeat bit for bit on one machine but drift on another (the first
    batch's losses agree to ~1e-8, then diverge): kernels pick their vector width and
    reduction order by CPU capability and BLAS, so a reader comparing two runs of one
    fingerprint needs these to tell why they differ.
    """
    import torch  # lazily: the report reads run folders without needing torch loaded

    found = {
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "blas": ",".join(re.findall(r"BLAS_INFO=(\w+)", torch.__config__.show())) or "unknown",
        "torch_threads": torch.get_num_threads(),
    }
    if str(device).startswith("cuda") and torch.cuda.is_available():
        found["gpu"] = torch.cuda.get_device_name(torch.device(device))
    return found


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


class RunFolder:
    """Paths and atomic I/O of one run."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.config = self.path / "config.yaml"
        self.eval_csv = self.path / "eval.csv"
        self.train_csv = self.path / "train.csv"
        self.summary = self.path / "summary.json"
        self.checkpoint = self.path / "checkpoint.pt"
        self.best_policy = self.path / "best_policy.pt"

    def claim(self, config: dict[str, Any], overwrite: bool = False) -> Path | None:
        """Make this folder the home of a run of `config` (a plain nested dict).

        A new or empty folder, or one whose recorded config agrees on every result key
        (`conf.run_identity`), is fine: the caller then skips or resumes. Otherwise it
        raises `RunConfigMismatch`, or with `overwrite` renames the old folder to
        `<name>.replaced-<time>` and returns that path (nothing is ever deleted).
        """
        if not self.path.is_dir() or not any(
            (self.path / name).exists() for name in ("config.yaml", "summary.json", "checkpoint.pt")
        ):
            return None
        recorded = (
            OmegaConf.to_container(OmegaConf.load(self.config)) if self.config.is_file() else {}
        )
        remedy = (
            "Use another out_dir (or hydra.run.dir), or pass overwrite=true to move the old "
            "folder aside (it is renamed, never deleted)."
        )
        return claim_folder(self.path, recorded, config, overwrite, remedy)

    def finished_summary(self) -> dict[str, Any] | None:
        """The summary of a finished run, or None if the run has not finished."""
        if not self.summary.is_file():
            return None
        summary = json.loads(self.summary.read_text())
        return summary if summary.get("status") == "finished" else None

    def score(self, last: int = LAST_EVALS) -> float:
        """Mean targets found over the last `last` evaluations in eval.csv (SPEC §7)."""
        with self.eval_csv.open() as handle:
            found = [float(row["targets_found"]) for row in csv.DictReader(handle)]
        if not found:
            raise ValueError(f"{self.eval_csv} has no evaluations")
        tail = found[-last:]
        return sum(tail) / len(tail)

    def write_summary(self, summary: dict[str, Any]) -> None:
        atomic_write_text(self.summary, json.dumps(summary, indent=2, sort_keys=True) + "\n")

    def save_checkpoint(self, state: dict[str, Any]) -> None:
        buffer = io.BytesIO()
        torch.save(state, buffer)
        atomic_write_bytes(self.checkpoint, buffer.getvalue())

    def save_best_policy(self, state: dict[str, Any]) -> None:
        """The loss module's weights at the best evaluation so far (learners only)."""
        buffer = io.BytesIO()
        torch.save(state, buffer)
        atomic_write_bytes(self.best_policy, buffer.getvalue())

    def load_checkpoint(self) -> dict[str, Any] | None:
        if not self.checkpoint.is_file():
            return None
        return torch.load(self.checkpoint, map_location="cpu", weights_only=False)
