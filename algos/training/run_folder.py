"""One run's output folder: atomic writes, checkpoints, the finished marker.

Layout (read by `benchmarks.report`):
    config.yaml    resolved configuration
    eval.csv       frames,episodes,updates,wall_time_s, then every metric of
                   envs.uav_search.EPISODE_METRICS (one row per evaluation, from frame 0)
    train.csv      frames,updates,loss,epsilon,frames_per_s,updates_per_s
    summary.json   status "finished", final and best metrics, frames, wall time, versions,
                   the machine (CPU, its vector ISA, BLAS), the cell's config fingerprint,
                   the absolute metric (the best policy on budget.absolute_episodes)
    checkpoint.pt  everything needed to resume bit-exactly at a batch boundary
    best_policy.pt learners: the weights at the best evaluation (the summary's "best" row)

A folder belongs to the config recorded in its config.yaml: asking it for another config
(`claim`) fails naming every differing key, unless `overwrite` moves the old folder aside.

Every file is written to a temporary sibling and renamed, so a crash never leaves a
half-written file and never loses what was already finished. The files are committed in
an order that keeps the folder consistent at every instant: the CSVs, then the
checkpoint that covers them, then summary.json, which marks the run finished. A resume
rewrites the CSVs from the checkpoint, and a summary whose eval.csv / train.csv do not
reach its frames (`incomplete`) does not count as finished. One process at a time trains
a folder (`lock`): the kernel releases the lock when its holder exits or dies, so a
crashed run's lock is taken over by the next one.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import os
import pickle
import platform
import re
import socket
import zipfile
from importlib import metadata
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf

from conf import run_format  # writes go through run_format.atomic_write_bytes (one place)

# The format shared with benchmarl_task, re-exported: the trainer's and the report's one
# import for run-folder things.
from conf.run_format import EVAL_COLUMNS as EVAL_COLUMNS
from conf.run_format import METRICS as METRICS
from conf.run_format import TRAIN_COLUMNS as TRAIN_COLUMNS
from conf.run_format import atomic_write_bytes as atomic_write_bytes
from conf.run_format import atomic_write_text as atomic_write_text
from conf.run_format import write_csv as write_csv
from conf.run_identity import ABSENT, claim_folder
from conf.run_identity import RunConfigMismatch as RunConfigMismatch  # raised by claim()

LAST_EVALS = 5
"""A run's score (SPEC §7): the mean targets found over its last this-many evaluations."""


LOCK_NAME = ".lock"
TEMPORARY_GLOB = ".*.tmp"


class CorruptRunFolder(ValueError):
    """A run-folder file that cannot be read; the message names it and the next step."""


class RunFolderBusy(RuntimeError):
    """Another process is training this run folder right now."""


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


class RunFolder(run_format.RunPaths):
    """Paths and atomic I/O of one run."""

    def __init__(self, path: str | Path):
        super().__init__(path)
        self.checkpoint = self.path / "checkpoint.pt"
        self.best_policy = self.path / "best_policy.pt"
        self._lock_handle: io.TextIOWrapper | None = None  # held by `lock`, closed by `unlock`

    def lock(self) -> None:
        """Become the one process training this folder, or raise `RunFolderBusy`.

        An exclusive `flock` on `.lock`, held until `unlock` or this process's exit (the
        kernel drops it when the process dies, so a crash leaves no stale lock). Only
        opens `.lock`: a finished run that is skipped stays untouched.
        """
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            handle = (self.path / LOCK_NAME).open("a+")
        except OSError as error:  # a read-only or full disk, a path through a file
            raise run_format.unwritable(self.path / LOCK_NAME, error) from error
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "unknown"
            handle.close()
            raise RunFolderBusy(
                f"run folder {self.path} is being trained by another process ({holder}; "
                f"lock {self.path / LOCK_NAME}); wait for it to finish (a finished run is "
                "then skipped) or stop it (a rerun resumes from its checkpoint)"
            ) from None
        self._lock_handle = handle

    def take_over(self) -> None:
        """About to write (under `lock`): say who holds the lock, for the message a second
        process prints, and remove the temporary files of writes a crash cut short."""
        handle = self._lock_handle
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
        handle.flush()
        for stale in self.path.glob(TEMPORARY_GLOB):
            stale.unlink(missing_ok=True)

    def unlock(self) -> None:
        if self._lock_handle is not None:
            fcntl.flock(self._lock_handle, fcntl.LOCK_UN)
            self._lock_handle.close()
            self._lock_handle = None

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
        remedy = (
            "Use another out_dir (or hydra.run.dir), or pass overwrite=true to move the old "
            "folder aside (it is renamed, never deleted)."
        )
        try:
            recorded = self.recorded_config(remedy)
        except CorruptRunFolder:
            if not overwrite:
                raise
            recorded = {ABSENT: ABSENT}  # unreadable: differs from any config, moved aside
        return claim_folder(self.path, recorded, config, overwrite, remedy)

    def recorded_config(self, remedy: str) -> dict[str, Any]:
        """config.yaml as a plain dict; `CorruptRunFolder` if it is missing or unreadable
        while the folder holds outputs (nothing then says which config made them)."""
        if not self.config.is_file():
            raise CorruptRunFolder(
                f"run folder {self.path} holds outputs but no config.yaml, so nothing says "
                f"which config made them. {remedy}"
            )
        try:
            recorded = OmegaConf.to_container(OmegaConf.load(self.config))
        except Exception as error:  # a YAML or OmegaConf error of any kind
            raise CorruptRunFolder(
                f"{self.config} cannot be read ({type(error).__name__}: {error}). {remedy}"
            ) from error
        if not isinstance(recorded, dict):
            raise CorruptRunFolder(f"{self.config} is not a mapping of config keys. {remedy}")
        return recorded

    def finished_summary(self) -> dict[str, Any] | None:
        """The summary of a finished run, or None if the run has not finished.

        A garbled summary.json raises `CorruptRunFolder` naming it. A summary whose CSVs do
        not reach it (`incomplete`) is not finished: the caller resumes the run.
        """
        return self.summary_status()[0]

    def summary_status(self) -> tuple[dict[str, Any] | None, str | None]:
        """(`finished_summary`, and why a summary that says finished does not count, or
        None), from one read of summary.json."""
        if not self.summary.is_file():
            return None, None
        try:
            summary = json.loads(self.summary.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise CorruptRunFolder(
                f"{self.summary} is not valid JSON ({error}); delete it and rerun: the run "
                "resumes from its checkpoint (or re-trains without one)"
            ) from error
        if not isinstance(summary, dict) or summary.get("status") != "finished":
            return None, None
        problem = self.incomplete(summary)
        return (summary if problem is None else None), problem

    def incomplete(self, summary: dict[str, Any]) -> str | None:
        """Why a "finished" summary is not backed by whole CSVs, or None if it is.

        eval.csv and train.csv must end at the summary's frames (the last evaluation and
        the last batch are both at the final frame), and hold as many rows as it says
        where it says (summaries written before `evaluations` / `batches` existed do not).
        """
        for path, count_key in ((self.eval_csv, "evaluations"), (self.train_csv, "batches")):
            frames = csv_frames(path)
            if frames is None:
                return f"{path.name} is missing or unreadable"
            if not frames or frames[-1] != summary.get("frames"):
                last = frames[-1] if frames else "no rows"
                return (
                    f"{path.name} ends at frame {last} but summary.json says the run "
                    f"finished at frame {summary.get('frames')}"
                )
            expected = summary.get(count_key)
            if expected is not None and len(frames) != expected:
                return f"{path.name} has {len(frames)} rows, summary.json says {expected}"
        return None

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
        run_format.atomic_write_bytes(self.checkpoint, buffer.getvalue())

    def save_best_policy(self, state: dict[str, Any]) -> None:
        """The loss module's weights at the best evaluation so far (learners only)."""
        buffer = io.BytesIO()
        torch.save(state, buffer)
        run_format.atomic_write_bytes(self.best_policy, buffer.getvalue())

    def load_best_policy(self) -> dict[str, Any] | None:
        """best_policy.pt ({"frames", "loss"}), or None if the run has none."""
        if not self.best_policy.is_file():
            return None
        return load_torch_file(
            self.best_policy,
            "delete it and rerun: the absolute metric is then measured on the final policy "
            "(checkpoint.pt) instead",
        )

    def load_checkpoint(self) -> dict[str, Any] | None:
        if not self.checkpoint.is_file():
            return None
        return load_torch_file(self.checkpoint, "delete it and rerun to re-train the run")


PLAIN_TYPES = (torch.Tensor, int, float, str, bool, type(None))


def load_torch_file(path: Path, remedy: str) -> dict[str, Any]:
    """A run folder's .pt file, loaded so that nothing in it can run.

    Run folders are shared, and a full unpickler runs any code a crafted file names, so
    `weights_only=True`: only tensors and plain containers are rebuilt, anything else is
    refused before it is called. The trainer writes nothing else (the replay buffer too
    is stored as plain dicts, `components.buffer_snapshot`); checkpoints of older
    versions, which pickled a TensorDict, are refused like a foreign file. Every refusal
    is `CorruptRunFolder`: one line naming the file and `remedy`.
    """
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        refused = re.search(r"Unsupported global: GLOBAL (\S+)", str(error))
        if refused is None:  # not a pickle the safe loader can parse: a damaged file
            raise CorruptRunFolder(f"{path} cannot be read (not a torch file); {remedy}") from None
        raise CorruptRunFolder(
            f"{path} holds objects other than tensors and plain values (refused: "
            f"{refused.group(1)}), so it was not loaded and nothing in it ran: it was "
            f"written by an older version of this suite, or crafted; {remedy}"
        ) from None
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, ValueError) as error:
        raise CorruptRunFolder(
            f"{path} cannot be read ({type(error).__name__}: {_first_line(error)}); {remedy}"
        ) from None
    foreign = _foreign_type(state)
    if not isinstance(state, dict) or foreign is not None:
        found = foreign or type(state).__name__
        raise CorruptRunFolder(
            f"{path} holds a {found}, not the tensors and plain values this suite writes: it "
            f"was written by an older version or by something else; {remedy}"
        )
    return state


def _foreign_type(value: Any) -> str | None:
    """The qualified name of the first value in `value` that is no tensor, plain scalar or
    plain container (an allowlisted class such as TensorDict passes the safe loader)."""
    if isinstance(value, dict | list | tuple):
        items = value.values() if isinstance(value, dict) else value
        keys = value.keys() if isinstance(value, dict) else ()
        for item in (*keys, *items):
            if (found := _foreign_type(item)) is not None:
                return found
        return None
    if isinstance(value, PLAIN_TYPES):
        return None
    return f"{type(value).__module__}.{type(value).__qualname__}"


def _first_line(error: Exception) -> str:
    return next((line.strip() for line in str(error).splitlines() if line.strip()), "")


def csv_frames(path: Path) -> list[int] | None:
    """The `frames` column of a run CSV, or None if the file is missing or unreadable."""
    try:
        with path.open(newline="") as handle:
            return [int(float(row["frames"])) for row in csv.DictReader(handle)]
    except (OSError, KeyError, ValueError, TypeError, csv.Error, UnicodeDecodeError):
        return None
