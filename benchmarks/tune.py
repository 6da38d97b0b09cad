"""Tune one learner on one scenario (SPEC §7, §9): a resumable Optuna study, then its
trials CSV and best values.

    python -m benchmarks.tune dqn [--scenario search] [--space wide] [--trials 16]
                              [--jobs 2] [--out runs/tuning] [--export results/tuning]
                              [--adopt] [hydra overrides ...]

The study itself is a Hydra multirun of `benchmarks.train` with the Optuna sweeper
(`conf/tune.yaml`: seeds 100 and 101, the `tune` budget, one search space for every
learner from `conf/tune_space/`). Its sqlite file `<out>/<scenario>/<study>.db` makes it
resumable: this command counts the trials already finished and launches only the rest,
so `--trials 16` twice runs 16 trials, and `--trials 24 --resume <study>` later adds 8. A
study is one experiment (`benchmarks/tune_identity.py`): its whole trial config but the
searched values, trial count aside; a run of another budget, env, override, seeds or space
is refused, naming the keys, and an exported study is extended only by a command that says
`--resume <study>`. Then it writes
`<export>/<scenario>/<study>_trials.csv` (every trial: values, parameters, state,
duration) and `<study>_best.yaml` (the best trial's `algo.*` values, the space, the cost).
`--adopt` then confirms the study (`benchmarks.confirm`: its best trials and the incumbent
retrained on fresh seeds, since the best of many noisy trials overstates itself) and, if
a trial wins there, makes its values the scenario's defaults: it writes
`conf/hparams_by_scenario/tuned_<scenario>_<algo>.yaml`, which the env preset picks over
`conf/algo/<algo>.yaml` (search's values, which stay the fallback of every scenario),
and moves the learner's committed cells on that scenario, trained with search's values,
to their `hparams=search` folders (`benchmarks/rehome.py`).

The export holds a copy of the study's sqlite file too, and that copy is what a fresh
clone continues with `--resume`: with no study under `<out>`, the exported one is copied
there first.
`--snapshot` exports an unfinished (even a running) study's file and trials CSV without
running anything, so a study that outlasts a session can be committed and resumed; its
best values are written only once the study has its `--trials`. A trial that a dead sweep
left RUNNING is retried first with its parameters, resuming its run folders'
checkpoints (`benchmarks/tune_requeue.py`); one `tune` of a study runs at a time, its sweep
holding the study's lock as long as it lives (a killed `tune` leaves no trial to retry).

The study is named after the learner and its fixed `algo.*` overrides, so a variant is a
study of its own: `python -m benchmarks.tune podqn --scenario unknown algo.front_end=linear`
is `podqn@front_end=linear`.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import optuna
import yaml

from algos.registry import Q_LEARNERS  # the spaces search Q-learning fields (no PPO space yet)
from algos.training.run_folder import atomic_write_text
from benchmarks.tune_identity import (
    IDENTITY,
    LEGACY_SPACE,
    StudyRefused,
    copy_study,
    digest,
    guard,
    load_study,
    restore_committed,
    storage_url,
    study_identity,
    trial_identity,
)
from benchmarks.tune_requeue import interrupted, requeue_interrupted, study_lock

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = tuple(sorted(path.stem for path in (ROOT / "conf" / "env").glob("*.yaml")))
SPACES = tuple(sorted(path.stem for path in (ROOT / "conf" / "tune_space").glob("*.yaml")))
DEFAULT_SPACE = "wide"
DEFAULTS_DIR = ROOT / "conf" / "hparams_by_scenario"
DONE_STATES = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.FAIL)
SAMPLER_SEED = 74
"""The TPE sampler's seed for a fresh study; a resumed one adds the trials already done,
so a continued study does not redraw its first (random start-up) trials."""


def study_name(algo: str, overrides: Sequence[str]) -> str:
    """The learner plus its fixed `algo.*` overrides: `podqn@front_end=linear`."""
    fixed = sorted(o.removeprefix("algo.") for o in overrides if o.startswith("algo."))
    return f"{algo}@{','.join(fixed)}" if fixed else algo


def finished(study: optuna.Study) -> int:
    """The study's trials that completed or failed; a RUNNING one, and one a dead sweep
    left that was retried (`benchmarks.tune_requeue`), are not counted."""
    retried = interrupted(study)
    return sum(t.state in DONE_STATES and t.number not in retried for t in study.trials)


def finished_trials(out: Path, name: str) -> int:
    """Finished trials of the study under `out` (0 if there is no study yet)."""
    study = load_study(out, name)
    return 0 if study is None else finished(study)


def study_space(out: Path, name: str) -> str | None:
    """The search space a study was run with (None if there is no study yet)."""
    study = load_study(out, name)
    return None if study is None else study.user_attrs.get("space", LEGACY_SPACE)


def _record(out: Path, name: str, space: str, trials: int, identity: dict | None = None) -> None:
    """The space searched, the trial count asked for (so an export can tell a finished
    study from one stopped part-way) and the identity (`guard` checked it)."""
    study = optuna.create_study(
        study_name=name, storage=storage_url(out, name), direction="maximize", load_if_exists=True
    )
    study.set_user_attr("space", space)
    if identity is not None:
        study.set_user_attr(IDENTITY, identity)
    study.set_user_attr("trials_planned", max(trials, study.user_attrs.get("trials_planned", 0)))


def quote_override(value: str) -> str:
    """A Hydra override value in single quotes, read verbatim (`=`, `@`, `,` included)."""
    return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"


def sweep_overrides(
    algo: str, scenario: str, space: str, out: Path, name: str, trials: int, jobs: int,
    done: int,
) -> list[str]:  # fmt: skip
    """The sweep's Hydra overrides for `trials` more trials of study `name`. Its name, file
    and folder are quoted: a variant's name holds `=` (`podqn@front_end=linear`), which Hydra's
    override grammar would otherwise refuse as a second assignment."""
    return [
        f"algo={algo}", f"env={scenario}", f"tune_space={space}",
        f"out_dir={quote_override(str(out))}",
        f"hydra.sweeper.study_name={quote_override(name)}", f"hydra.sweeper.n_trials={trials}",
        f"hydra.sweeper.n_jobs={jobs}", f"hydra.launcher.n_jobs={jobs}",
        f"hydra.sweeper.storage={quote_override(storage_url(out, name))}",
        f"hydra.sweeper.sampler.seed={SAMPLER_SEED + done}",
    ]  # fmt: skip


def run_study(
    algo: str, scenario: str, space: str, trials: int, jobs: int, out: Path,
    overrides: Sequence[str], export_dir: Path, resume: str | None = None,
) -> int:  # fmt: skip
    """Launch the trials still to run; returns the sweep's exit status (0 if none to run).
    `StudyRefused` before anything is written if the study would not be one experiment."""
    name = study_name(algo, overrides)
    identity = trial_identity(algo, scenario, space, overrides)
    guard(name, scenario, out, export_dir, identity, resume)
    if resume and restore_committed(out, name, export_dir):
        print(f"[tune] {scenario}/{name}: continuing the exported study {export_dir / name}.db")
    done = finished_trials(out, name)
    remaining = trials - done
    if remaining <= 0:
        print(f"[tune] {scenario}/{name}: {trials} trials already finished")
        return 0
    with study_lock(out, name) as lock:
        _record(out, name, space, trials, identity)
        retried = requeue_interrupted(load_study(out, name))
        if retried:
            print(f"[tune] {scenario}/{name}: retrying interrupted trial(s) {retried} first")
        command = [
            sys.executable, "-m", "benchmarks.train", "--config-name", "tune", "-m",
            *sweep_overrides(algo, scenario, space, out, name, remaining, jobs, done),
            *overrides,
        ]  # fmt: skip
        print(f"[tune] {scenario}/{name}: {remaining} of {trials} trials to run ({space} space)")
        # The sweep inherits the lock: a killed `tune` must not free it while its trial runs.
        return subprocess.run(command, cwd=ROOT, check=False, pass_fds=(lock.fileno(),)).returncode


def _describe(distribution: optuna.distributions.BaseDistribution) -> dict:
    if isinstance(distribution, optuna.distributions.CategoricalDistribution):
        return {"choices": list(distribution.choices)}
    # optuna 2.x (hydra-optuna-sweeper's pin) names the log scale in the class, not a field
    log = getattr(distribution, "log", type(distribution).__name__.startswith(("Log", "IntLog")))
    return {"low": distribution.low, "high": distribution.high, "log": log}


def _space_of(study: optuna.Study) -> dict:
    """Each parameter's range over the study's trials (what the study searched)."""
    space = {}
    for trial in study.trials:
        for key, distribution in trial.distributions.items():
            space[key.removeprefix("algo.")] = _describe(distribution)
    return dict(sorted(space.items()))


def snapshot(name: str, scenario: str, out: Path, export_dir: Path) -> optuna.Study:
    """Export the study's sqlite file and its trials CSV (every trial so far)."""
    study = load_study(out, name)
    if study is None:
        raise SystemExit(f"[tune] {scenario}/{name}: no study under {out}")
    copy_study(out / f"{name}.db", export_dir / f"{name}.db")
    frame = study.trials_dataframe()
    if "number" in frame:  # (a study with no trial yet has no columns)
        frame["interrupted"] = frame["number"].isin(interrupted(study))  # retried: no trial
    atomic_write_text(export_dir / f"{name}_trials.csv", frame.to_csv(index=False))
    return study


def export(name: str, scenario: str, out: Path, export_dir: Path) -> dict:
    """Snapshot the study, then write its best values; return the best-values document."""
    study = snapshot(name, scenario, out, export_dir)
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        raise SystemExit(f"[tune] {scenario}/{name}: no completed trial to export")
    best = study.best_trial
    retried = interrupted(study)  # their end is when the retry began: no trial time
    seconds = sum(
        (t.datetime_complete - t.datetime_start).total_seconds()
        for t in study.trials
        if t.datetime_complete is not None
        and t.datetime_start is not None
        and t.number not in retried
    )
    document = {
        "algo": name.split("@", 1)[0],
        "study": name,
        "scenario": scenario,
        "space": study.user_attrs.get("space", LEGACY_SPACE),
        "identity": digest(study_identity(study, scenario)),  # benchmarks.tune_identity
        "objective": "mean over tuning seeds of mean targets found over the last 5 evaluations",
        "best_value": float(best.value),
        "best_trial": best.number,
        "trials_planned": study.user_attrs.get("trials_planned"),
        "trials_complete": len(complete),
        "trials_failed": sum(t.state == optuna.trial.TrialState.FAIL for t in study.trials)
        - len(retried),
        "trials_interrupted": len(retried),
        "trial_seconds_total": round(seconds, 1),
        "values": {k.removeprefix("algo."): v for k, v in sorted(best.params.items())},
        "distributions": _space_of(study),
    }
    atomic_write_text(export_dir / f"{name}_best.yaml", yaml.safe_dump(document, sort_keys=False))
    return document


def defaults_file(scenario: str, algo: str, defaults_dir: Path = DEFAULTS_DIR) -> Path:
    """Where a scenario's adopted defaults for a learner live (the env preset reads it)."""
    return defaults_dir / f"tuned_{scenario}_{algo}.yaml"


def adopted_defaults(defaults_dir: Path = DEFAULTS_DIR) -> list[tuple[str, str]]:
    """(scenario, learner) of every adopted defaults file, read back from its name."""
    return sorted(
        tuple(path.stem.removeprefix("tuned_").split("_", 1))  # learners' names hold "_"
        for path in defaults_dir.glob("tuned_*.yaml")
    )


def variant_choice(study: str) -> str:
    """The `hparams` choice that runs a variant study's adopted values, from the study's
    fixed overrides: `podqn@front_end=linear` -> `front_end-linear` (`=` and `,` would
    not parse as a Hydra group choice, so they become `-` and `+`)."""
    fixed = study.partition("@")[2]
    if not fixed:
        raise ValueError(f"{study} is not a variant study")
    return fixed.replace("=", "-").replace(",", "+")


def adopt_variant(document: dict, defaults_dir: Path = DEFAULTS_DIR) -> Path:
    """A variant's confirmed values are not its learner's defaults (the learner keeps its
    own), so they get an `hparams` choice of their own: `conf/hparams/<choice>.yaml` sets
    the variant's fixed fields and `conf/hparams_by_scenario/<choice>_<scenario>_<algo>.yaml`
    its values on the scenario, which the env preset picks as it picks a learner's. So
    `algo=podqn hparams=front_end-linear env=unknown` is the variant with its `unknown`
    values, and on a scenario without its study, the variant with search's."""
    algo, scenario, study = document["algo"], document["scenario"], document["study"]
    choice = variant_choice(study)
    fields = {}
    for part in study.partition("@")[2].split(","):
        key, _, value = part.partition("=")
        fields[key] = yaml.safe_load(value)
    choice_file = defaults_dir.parent / "hparams" / f"{choice}.yaml"
    header = (
        "# @package _global_\n"
        f"# {study} (SPEC §9 ablation) with its own tuned values where its study was\n"
        f"# confirmed (conf/hparams_by_scenario/{choice}_<scenario>_{algo}.yaml), search's\n"
        f"# elsewhere; written by `benchmarks.confirm --adopt`.\n"
    )
    _write_values(choice_file, header, {"algo": fields})
    path = defaults_dir / f"{choice}_{scenario}_{algo}.yaml"
    header = (
        "# @package algo\n"
        f"# {study}'s values on env={scenario} with hparams={choice}: trial "
        f"{document['best_trial']} of\n# results/tuning/{scenario}/{study}_trials.csv, "
        f"confirmed on fresh seeds at {document['confirm_mean']:.2f}\n"
        f"# ({study}_confirm.yaml); written by `benchmarks.confirm --adopt`.\n"
    )
    return _write_values(path, header, document["values"])


def _write_values(path: Path, header: str, values: dict) -> Path:
    """A config file Hydra composes (a choice or a scenario's values): header, then values."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, header + yaml.safe_dump(values, sort_keys=True))
    return path


def adopt(document: dict, defaults_dir: Path = DEFAULTS_DIR) -> Path:
    """Make a study's best values its scenario's defaults for its learner (a variant
    study's: for the variant's own `hparams` choice, `adopt_variant`)."""
    algo, scenario = document["algo"], document["scenario"]
    if document["study"] != algo:
        if "confirm_mean" not in document:
            raise SystemExit(f"[tune] {document['study']}: a variant adopts confirmed values only")
        return adopt_variant(document, defaults_dir)
    if scenario == "search":
        raise SystemExit(
            "[tune] search's values are conf/algo/<algo>.yaml, every scenario's fallback: "
            "edit that file (a test checks it against results/tuning/search/)"
        )
    path = defaults_file(scenario, algo, defaults_dir)
    confirmed = (
        f", confirmed on fresh\n# seeds at {document['confirm_mean']:.2f} ({algo}_confirm.yaml)"
        if "confirm_mean" in document
        else ""
    )
    header = (
        "# @package algo\n"
        f"# {algo}'s defaults on env={scenario} (SPEC §9): trial {document['best_trial']} of\n"
        f"# results/tuning/{scenario}/{algo}_trials.csv (objective {document['best_value']:.2f})"
        f"{confirmed}; written by `benchmarks.confirm --adopt`.\n"
    )
    return _write_values(path, header, document["values"])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.tune", description=__doc__)
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("algo", choices=Q_LEARNERS, help="the learner to tune")
    parser.add_argument("--scenario", choices=SCENARIOS, default="search", help="env preset")
    parser.add_argument("--space", choices=SPACES, default=DEFAULT_SPACE, help="conf/tune_space/")
    parser.add_argument("--trials", type=int, default=16, help="total trials of the study")
    parser.add_argument("--jobs", type=int, default=2, help="trials run in parallel")
    parser.add_argument("--out", type=Path, default=Path("runs/tuning"))
    parser.add_argument("--export", type=Path, default=Path("results/tuning"))
    parser.add_argument(
        "--adopt", action="store_true",
        help="confirm on fresh seeds (benchmarks.confirm), then adopt a trial that wins",
    )  # fmt: skip
    parser.add_argument(
        "--snapshot", action="store_true",
        help="export the study's file and trials CSV as they are now; run no trial",
    )  # fmt: skip
    parser.add_argument(
        "--resume", metavar="STUDY", help="extend this exported study (of the same config)"
    )
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides, e.g. budget=smoke")
    args = parser.parse_intermixed_args(argv)
    if args.trials < 1 or args.jobs < 1:
        parser.error("--trials and --jobs must be >= 1")
    out = args.out.resolve() / args.scenario
    export_dir = args.export / args.scenario
    try:
        return _run(args, out, export_dir)
    except StudyRefused as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace, out: Path, export_dir: Path) -> int:
    name = study_name(args.algo, args.overrides)
    if args.snapshot:
        guard(name, args.scenario, out, export_dir, None, args.resume)
        study = snapshot(name, args.scenario, out, export_dir)
        done = finished(study)
        print(f"[tune] {args.scenario}/{name}: {done} finished trials exported to {export_dir}")
        return 0
    status = run_study(
        args.algo, args.scenario, args.space, args.trials, args.jobs, out, args.overrides,
        export_dir, args.resume,
    )  # fmt: skip
    if status != 0:
        print(f"[tune] the sweep exited with status {status}", file=sys.stderr)
        return status
    document = export(name, args.scenario, out, export_dir)
    print(yaml.safe_dump(document, sort_keys=False), end="")
    if args.adopt:  # a process of its own: benchmarks.confirm builds on this module
        command = [
            sys.executable, "-m", "benchmarks.confirm", args.algo, "--scenario", args.scenario,
            "--out", str(args.out.resolve()), "--export", str(args.export.resolve()), "--adopt",
            *args.overrides,
        ]  # fmt: skip
        return subprocess.run(command, cwd=ROOT, check=False).returncode
    return 0


if __name__ == "__main__":
    sys.exit(main())
