"""The run-folder format both runners write: the trainer (`algos.training.run_folder`) and the
BenchMARL runner (`benchmarl_task.outputs`, in its own venv, where `algos` cannot be
imported). One definition of the columns, the atomic write and the summary's picks, so
the two cannot drift apart; the report (`benchmarks.report.sweep_runs`) reads what they write.

    config.yaml    what was run
    eval.csv       EVAL_COLUMNS, one row per evaluation, from frame 0
    train.csv      TRAIN_COLUMNS, one row per collected batch (BenchMARL: per iteration)
    summary.json   status "finished" (written last), `summary_metrics`' final and best, ...

Every file is written to a temporary sibling and renamed (`atomic_write_bytes`), so a
crash never leaves a half-written file.
"""

from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path
from typing import Any

from envs.uav_search import EPISODE_METRICS

METRICS = EPISODE_METRICS
"""What every evaluation records: the env's own episode statistics (declared once there)."""
EVAL_COLUMNS = ("frames", "episodes", "updates", "wall_time_s", *METRICS)
TRAIN_COLUMNS = (
    "frames", "updates", "loss", "epsilon", "frames_per_s", "updates_per_s", "update_mode",
)  # fmt: skip
"""update_mode: how the batch's updates ran (`algos.training.stacked.StackedUpdate.mode`: direct,
vmap or loop; empty for non-learners, BenchMARL and rows written before it existed)."""


class WriteError(OSError):
    """A run-folder file could not be written (a read-only or full disk, a path through a
    file): one line naming the file and the OS error, which the CLIs print with exit 2."""

    def __str__(self) -> str:  # OSError's own would be "[Errno 28] ...: '<file>'"
        return (
            f"cannot write {self.filename}: {self.strerror}; make room or write access on "
            "that disk, or use another out_dir"
        )


def unwritable(path: Path, error: OSError) -> WriteError:
    """`error` of writing `path` as a `WriteError` (its errno kept)."""
    return WriteError(error.errno, error.strerror or str(error), str(path))


def atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; results are meant to be shared
        os.replace(tmp, path)
    except BaseException as error:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        if isinstance(error, OSError) and not isinstance(error, WriteError):
            raise unwritable(path, error) from error
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def write_csv(path: Path, columns: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buffer.getvalue())


def summary_metrics(rows: list[dict[str, Any]]) -> tuple[dict[str, float], dict[str, float]]:
    """(final, best) evaluation of a run: the last row; the most targets found, then the
    highest reward, first of equals (the policy `best_policy.pt` keeps)."""
    final = {k: rows[-1][k] for k in METRICS}
    best_row = max(rows, key=lambda r: (r["targets_found"], r["episode_reward"]))
    return final, {k: best_row[k] for k in METRICS}


class RunPaths:
    """The files of one run folder, as both runners name them."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.config = self.path / "config.yaml"
        self.eval_csv = self.path / "eval.csv"
        self.train_csv = self.path / "train.csv"
        self.summary = self.path / "summary.json"
