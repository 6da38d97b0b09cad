"""A study's interrupted trials, retried where they stopped (benchmarks.tune).

A sweep killed mid-trial (the session ends, the machine reboots, Ctrl-C) leaves that
trial RUNNING in the study file for good: Optuna 2.10, hydra-optuna-sweeper's pin, has
no heartbeat that the sweeper turns on. Left alone it only costs a count (`tune.finished`
skips it and the resumed study draws another trial in its place), but the work it had
done is lost: on this 2-core machine a trial takes 25-60 minutes, and a session that ends
mid-trial threw away up to an hour per study it ran.

So before a sweep starts, under a lock that only one `benchmarks.tune` of the study
holds (a RUNNING trial is then certainly a dead one), each RUNNING trial is marked
FAIL, listed in the study's user attribute `interrupted_trials` (which `tune.finished`
and the export do not count as a trial) and enqueued again with the same parameters.
The sweeper's first `ask()` pops the enqueued copy, and since a trial's run folders are
named after its parameters, its training resumes from the checkpoints the dead trial
left (the `tune` budget checkpoints at its half-way point).
"""

from __future__ import annotations

import fcntl
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

import optuna

INTERRUPTED = "interrupted_trials"
RUNNING = optuna.trial.TrialState.RUNNING


def interrupted(study: optuna.Study) -> set[int]:
    """The numbers of the study's trials that a dead sweep left and a retry replaced."""
    return set(study.user_attrs.get(INTERRUPTED, []))


@contextmanager
def study_lock(out: Path, name: str) -> Iterator[IO]:
    """Hold `<out>/<name>.lock` while a sweep of the study runs: a second `tune` of the
    same study refuses to start (it would requeue the first one's live trials). Yields the
    locked file, for the sweep to inherit: an flock belongs to the open file, so a sweep
    holding it keeps the study locked after a killed `tune` (`kill -9` runs no `finally`),
    and its live trial is never taken for a dead one."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / f"{name}.lock", "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SystemExit(
                f"[tune] {name}: another benchmarks.tune (or the sweep of a killed one) is "
                f"running this study under {out}; wait for it, or use --snapshot to export it "
                "as it stands"
            ) from None
        try:
            yield handle
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def requeue_interrupted(study: optuna.Study) -> list[int]:
    """Mark the study's RUNNING trials interrupted and enqueue each one's parameters
    again; returns their numbers. Call it only under `study_lock`."""
    stale = [trial for trial in study.trials if trial.state == RUNNING]
    if not stale:
        return []
    numbers = [trial.number for trial in stale]
    study.set_user_attr(INTERRUPTED, sorted(interrupted(study) | set(numbers)))
    for trial in stale:
        study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
        with warnings.catch_warnings():  # "experimental" in 2.10; stable since Optuna 3
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            study.enqueue_trial(trial.params)
    return numbers
