"""Tune one learner (SPEC §7): a resumable Optuna study, then its trials CSV and best values.

    python -m benchmarks.tune dqn [--trials 16] [--jobs 2] [--out runs/tuning]
                              [--export results/tuning] [hydra overrides ...]

The study itself is a Hydra multirun of `benchmarks.train` with the Optuna sweeper
(`conf/tune.yaml`: env=search, seeds 100 and 101, the `tune` budget, one search space for
every learner). Its sqlite file `<out>/<algo>.db` makes it resumable: this command counts
the trials already finished and launches only the rest, so `--trials 16` twice runs 16
trials, and `--trials 24` later adds 8. Then it writes `<export>/<algo>_trials.csv`
(every trial: values, parameters, state, duration) and `<export>/<algo>_best.yaml` (the
best trial's `algo.*` values, ready to become `conf/algo/<algo>.yaml`, and the cost).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import optuna
import yaml

from algos.registry import LEARNERS
from algos.run_folder import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
DONE_STATES = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.FAIL)
SAMPLER_SEED = 74
"""The TPE sampler's seed for a fresh study; a resumed one adds the trials already done,
so a continued study does not redraw its first (random start-up) trials."""


def storage_url(out: Path, algo: str) -> str:
    return f"sqlite:///{out / f'{algo}.db'}"


def finished_trials(out: Path, algo: str) -> int:
    """Trials of the study that completed or failed (0 if there is no study yet)."""
    if not (out / f"{algo}.db").is_file():
        return 0
    study = optuna.load_study(study_name=algo, storage=storage_url(out, algo))
    return sum(trial.state in DONE_STATES for trial in study.trials)


def run_study(algo: str, trials: int, jobs: int, out: Path, overrides: Sequence[str]) -> int:
    """Launch the trials still to run; returns the sweep's exit status (0 if none to run)."""
    done = finished_trials(out, algo)
    remaining = trials - done
    if remaining <= 0:
        print(f"[tune] {algo}: {trials} trials already finished")
        return 0
    out.mkdir(parents=True, exist_ok=True)
    command = [
        sys.executable, "-m", "benchmarks.train", "--config-name", "tune", "-m",
        f"algo={algo}", f"out_dir={out}", f"hydra.sweeper.n_trials={remaining}",
        f"hydra.sweeper.n_jobs={jobs}", f"hydra.launcher.n_jobs={jobs}",
        f"hydra.sweeper.storage={storage_url(out, algo)}",
        f"hydra.sweeper.sampler.seed={SAMPLER_SEED + done}", *overrides,
    ]  # fmt: skip
    print(f"[tune] {algo}: {remaining} of {trials} trials to run")
    return subprocess.run(command, cwd=ROOT, check=False).returncode


def export(algo: str, out: Path, export_dir: Path) -> dict:
    """Write the trials CSV and the best values; return the best-values document."""
    study = optuna.load_study(study_name=algo, storage=storage_url(out, algo))
    frame = study.trials_dataframe()
    export_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(export_dir / f"{algo}_trials.csv", frame.to_csv(index=False))
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        raise SystemExit(f"[tune] {algo}: no completed trial to export")
    best = study.best_trial
    seconds = sum(
        (t.datetime_complete - t.datetime_start).total_seconds()
        for t in study.trials
        if t.datetime_complete is not None and t.datetime_start is not None
    )
    document = {
        "algo": algo,
        "objective": "mean over tuning seeds of mean targets found over the last 5 evaluations",
        "best_value": float(best.value),
        "best_trial": best.number,
        "trials_complete": len(complete),
        "trials_failed": sum(t.state == optuna.trial.TrialState.FAIL for t in study.trials),
        "trial_seconds_total": round(seconds, 1),
        "values": {k.removeprefix("algo."): v for k, v in sorted(best.params.items())},
    }
    atomic_write_text(export_dir / f"{algo}_best.yaml", yaml.safe_dump(document, sort_keys=False))
    return document


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.tune", description=__doc__)
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("algo", choices=LEARNERS, help="the learner to tune")
    parser.add_argument("--trials", type=int, default=16, help="total trials of the study")
    parser.add_argument("--jobs", type=int, default=2, help="trials run in parallel")
    parser.add_argument("--out", type=Path, default=Path("runs/tuning"))
    parser.add_argument("--export", type=Path, default=Path("results/tuning"))
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides, e.g. budget=smoke")
    args = parser.parse_intermixed_args(argv)
    if args.trials < 1 or args.jobs < 1:
        parser.error("--trials and --jobs must be >= 1")
    status = run_study(args.algo, args.trials, args.jobs, args.out.resolve(), args.overrides)
    if status != 0:
        print(f"[tune] the sweep exited with status {status}", file=sys.stderr)
        return status
    document = export(args.algo, args.out.resolve(), args.export)
    print(yaml.safe_dump(document, sort_keys=False), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
