"""Confirm a finished study on fresh seeds before its values become defaults (SPEC §9).

    python -m benchmarks.confirm dueling_dqn --scenario unknown [--top 3] [--adopt]
                                 [--committed] [--out runs/tuning] [--export results/tuning]
                                 [hydra overrides ...]

A study's best trial overstates itself: it is the maximum of 24 noisy two-seed scores
(the winner's curse), and on `unknown` the first finished study's best (12.37) sat within
the two tuning seeds' spread of the values it would replace (12.08: 11.89 / 12.26). So a
study's values are adopted only after a second, small experiment that does not select on
its own noise: the study's `--top` best trials and the incumbent (what the scenario
composes today, without overrides: search's values unless a scenario file was adopted
before) each train on the confirmation seeds 200-202, disjoint from the tuning seeds
(100, 101) and from the reporting seeds (0-4), at the study's own `tune` budget. The
highest confirmed mean wins; a trial's values are adopted only if they beat the
incumbent there, and otherwise the scenario keeps what it has.

It writes `<export>/<scenario>/<study>_confirm.csv` (one row per candidate and seed) and
`<study>_confirm.yaml` (each candidate's values and scores, the winner, the decision).
Each candidate trains in `<out>/<scenario>/confirm/<study>/<candidate>/`, so an
interrupted confirmation resumes (finished seeds are skipped). `--adopt` then writes the
winner's values as the scenario's defaults (`benchmarks.tune.adopt`) and moves the
learner's committed cells trained with the old values to their `hparams=search` folders;
a variant study's winner becomes the variant's own `hparams` choice instead
(`benchmarks.tune.adopt_variant`: `hparams=front_end-linear` for `podqn@front_end=linear`),
and the learner's defaults and cells stay as they are.

The verdict's `adopt` is the rule's decision, its `adopted` whether it is applied. They can
differ for a while: adopting a learner's values makes its committed cells on the scenario
the `hparams=search` row, so the adoption lands with the retrained cells, which take hours,
while the verdict can land at once. `--committed --adopt` then applies the exported verdict
without the candidates' run folders (a fresh clone has none), and the tests hold every
committed scenario's defaults to the verdicts marked `adopted`.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import optuna
import pandas as pd
import yaml

from algos.registry import Q_LEARNERS  # the spaces search Q-learning fields (no PPO space yet)
from algos.training.run_folder import RunFolder, atomic_write_text
from benchmarks import rehome, tune, tune_identity

CONFIRM_SEEDS = (200, 201, 202)
"""Disjoint from the tuning seeds (conf/tune.yaml: 100, 101) and the reporting seeds (0-4)."""
INCUMBENT = "incumbent"


def candidates(study: optuna.Study, top: int) -> list[dict]:
    """The incumbent, then the study's `top` best completed trials (best first)."""
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    best = sorted(complete, key=lambda t: (-t.value, t.number))[:top]
    rows = [{"label": INCUMBENT, "trial": None, "study_value": None, "values": {}}]
    for trial in best:
        values = {k.removeprefix("algo."): v for k, v in sorted(trial.params.items())}
        rows.append(
            {"label": f"trial{trial.number}", "trial": trial.number,
             "study_value": float(trial.value), "values": values}
        )  # fmt: skip
    return rows


def train_command(algo: str, scenario: str, out_dir: Path, values: dict, overrides) -> list:
    """One stacked run of the confirmation seeds with `values` as `algo.*` overrides. The
    folder is quoted: a variant study's folder holds `=` (`confirm/podqn@front_end=linear/`),
    which Hydra's override grammar would otherwise refuse."""
    seeds = ",".join(str(seed) for seed in CONFIRM_SEEDS)
    return [
        sys.executable, "-m", "benchmarks.train", "--config-name", "tune",
        f"algo={algo}", f"env={scenario}", f"out_dir={tune.quote_override(str(out_dir))}",
        f"seed={CONFIRM_SEEDS[0]}", f"seeds=[{seeds}]",
        *(f"algo.{key}={value!r}" for key, value in values.items()), *overrides,
    ]  # fmt: skip


def finished_runs(out_dir: Path) -> dict[int, Path]:
    """Each finished confirmation seed's run folder under `out_dir`."""
    found = {}
    for seed in CONFIRM_SEEDS:
        runs = [p.parent for p in out_dir.glob(f"**/seed{seed}/summary.json")]
        if len(runs) > 1:
            raise SystemExit(f"[confirm] {out_dir} holds {len(runs)} runs of seed {seed}")
        if runs:
            found[seed] = runs[0]
    return found


def recorded_values(config: dict, keys) -> dict:
    """The `algo.*` values a run's config recorded for `keys` (the incumbent's, for the
    verdict)."""
    return {key: config["algo"][key] for key in sorted(keys) if key in config["algo"]}


def recorded_protocol(config: dict) -> dict:
    """What the candidates trained for (budget, frames, epsilon's floor, UAVs): the verdict
    holds for that horizon only, and the reporting grids train longer and at more counts
    (a winner at the `tune` budget's 40,000 frames may not be one at 80,000)."""
    budget = config["budget"]
    return {
        "budget": budget["name"], "total_frames": budget["total_frames"],
        "eps_anneal_frames": budget["eps_anneal_frames"], "n_uavs": config["env"]["n_uavs"],
    }  # fmt: skip


def confirm(
    algo: str, scenario: str, top: int, out: Path, export_dir: Path, overrides: Sequence[str]
) -> dict:
    """Train every candidate on the confirmation seeds; write and return the decision."""
    name = tune.study_name(algo, overrides)
    study = tune.load_study(out, name)
    if study is None:
        raise SystemExit(f"[confirm] {scenario}/{name}: no study under {out} (run tune first)")
    planned = study.user_attrs.get("trials_planned", 0)
    done = tune.finished(study)
    if done < planned:
        raise SystemExit(
            f"[confirm] {scenario}/{name}: {done} of {planned} trials finished; "
            "confirm a study once it has all its trials"
        )
    rows, runs_of = candidates(study, top), {}
    for row in rows:
        folder = out / "confirm" / name / row["label"]
        print(f"[confirm] {scenario}/{name}: {row['label']} on seeds {list(CONFIRM_SEEDS)}")
        command = train_command(algo, scenario, folder, row["values"], overrides)
        status = subprocess.run(command, cwd=tune.ROOT, check=False).returncode
        runs = finished_runs(folder)
        if status != 0 or len(runs) != len(CONFIRM_SEEDS):
            raise SystemExit(f"[confirm] {row['label']}: training exited with status {status}")
        row["confirm_scores"] = {seed: RunFolder(run).score() for seed, run in runs.items()}
        row["confirm_mean"] = statistics.fmean(row["confirm_scores"].values())
        runs_of[row["label"]] = runs
    # The incumbent ran without overrides: the verdict shows what it ran with.
    incumbent = RunFolder(runs_of[INCUMBENT][CONFIRM_SEEDS[0]])
    config = incumbent.recorded_config("Delete the folder to retrain it.")
    searched = set().union(*(row["values"] for row in rows))
    rows[0]["values"] = recorded_values(config, searched)
    winner = max(rows, key=lambda row: (row["confirm_mean"], row["label"] == INCUMBENT))
    earlier = read_verdict(export_dir, name) or {}
    document = {
        "algo": algo, "study": name, "scenario": scenario, "seeds": list(CONFIRM_SEEDS),
        "rule": "highest mean over the confirmation seeds; the incumbent wins ties",
        "protocol": recorded_protocol(config),
        "winner": winner["label"], "adopt": winner["label"] != INCUMBENT,
        # Whether the winner's values are the defaults now (`--adopt` sets it): a verdict
        # can land before its adoption, which needs the scenario's grid cells retrained.
        "adopted": bool(earlier.get("adopted")) and earlier.get("winner") == winner["label"],
        "candidates": rows,
    }  # fmt: skip
    table = pd.DataFrame(
        [
            {
                "candidate": row["label"],
                "trial": row["trial"],
                "study_value": row["study_value"],
                "seed": seed,
                "score": score,
            }
            for row in rows
            for seed, score in row["confirm_scores"].items()
        ]
    )
    atomic_write_text(export_dir / f"{name}_confirm.csv", table.to_csv(index=False))
    write_verdict(document, export_dir)
    return document


def verdict_path(export_dir: Path, name: str) -> Path:
    return export_dir / f"{name}_confirm.yaml"


def write_verdict(document: dict, export_dir: Path) -> None:
    text = yaml.safe_dump(document, sort_keys=False)
    atomic_write_text(verdict_path(export_dir, document["study"]), text)


def read_verdict(export_dir: Path, name: str) -> dict | None:
    """The verdict an earlier confirmation wrote, if any."""
    path = verdict_path(export_dir, name)
    return yaml.safe_load(path.read_text()) if path.is_file() else None


def committed_verdict(export_dir: Path, name: str) -> dict:
    """The exported verdict (`--committed`), so that adopting it needs none of the
    candidates' run folders (a fresh clone has only the export)."""
    document = read_verdict(export_dir, name)
    if document is None:
        path = verdict_path(export_dir, name)
        raise SystemExit(f"[confirm] no confirmation at {path}: run without --committed")
    return document


def adopt_confirmed(document: dict, defaults_dir: Path = tune.DEFAULTS_DIR) -> Path | None:
    """Write the confirmed winner's values as the scenario's defaults (None: it kept them)."""
    if not document["adopt"]:
        return None
    winner = next(row for row in document["candidates"] if row["label"] == document["winner"])
    best = {
        "algo": document["algo"], "study": document["study"], "scenario": document["scenario"],
        "best_value": winner["study_value"], "best_trial": winner["trial"],
        "confirm_mean": winner["confirm_mean"], "values": winner["values"],
    }  # fmt: skip
    return tune.adopt(best, defaults_dir)


def planned_moves(document: dict, grids: Path, conf_dir: Path) -> list[tuple[Path, Path]]:
    """The cell moves adopting `document` needs, planned (every rehome check made) against
    a copy of `conf_dir` holding the new defaults: nothing in the tree is written yet."""
    if not document["adopt"] or document["study"] != document["algo"]:
        return []  # nothing adopted, or a variant's own `hparams` choice: no cell moves
    with tempfile.TemporaryDirectory(prefix="adopt-") as scratch:
        staged = Path(scratch) / "conf"
        shutil.copytree(conf_dir, staged, ignore=shutil.ignore_patterns("__pycache__"))
        adopt_confirmed(document, staged / "hparams_by_scenario")
        return rehome.rehome(grids, document["scenario"], document["algo"], True, staged)


def apply_verdict(
    document: dict, export_dir: Path, defaults_dir: Path = tune.DEFAULTS_DIR,
    grids: Path = tune.ROOT / "results" / "grids", conf_dir: Path = rehome.CONF_DIR,
) -> Path | None:  # fmt: skip
    """`--adopt`: one transaction. Every check first (`planned_moves`: rehome's included),
    then the cells move to their `hparams=search` folders, then the winner becomes the
    default, then the verdict records it. Each step leaves a tree whose cells are what
    their folders compose (a moved cell is its `hparams=search` row under the old defaults
    too), and a rerun completes whatever a failure or a kill left undone."""
    moves = planned_moves(document, grids, conf_dir)
    rehome.apply_moves(moves, grids, document["scenario"], document["algo"])
    written = adopt_confirmed(document, defaults_dir)
    document["adopted"] = written is not None
    write_verdict(document, export_dir)
    return written


def same_protocol(algo: str, scenario: str, out: Path, name: str, overrides) -> None:
    """Refuse (`StudyRefused`) overrides that make the candidates' runs another experiment
    than the study's trials (a `budget=smoke` confirmation of a `tune`-budget study)."""
    study = tune.load_study(out, name)
    if study is None:
        return  # `confirm` says there is no study
    space = study.user_attrs.get("space", tune.LEGACY_SPACE)
    wanted = tune_identity.trial_identity(algo, scenario, space, overrides)
    tune_identity.check(study, scenario, wanted, out)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.confirm", description=__doc__)
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("algo", choices=Q_LEARNERS, help="the learner whose study to confirm")
    parser.add_argument("--scenario", choices=tune.SCENARIOS, default="unknown", help="env preset")
    parser.add_argument("--top", type=int, default=3, help="best trials confirmed")
    parser.add_argument("--out", type=Path, default=Path("runs/tuning"))
    parser.add_argument("--export", type=Path, default=Path("results/tuning"))
    parser.add_argument("--adopt", action="store_true", help="write the winner as the default")
    parser.add_argument(
        "--committed", action="store_true",
        help="train nothing: read the exported verdict (e.g. to --adopt it on a fresh clone)",
    )  # fmt: skip
    parser.add_argument(
        "overrides", nargs="*", help="the study's fixed overrides, e.g. budget=smoke"
    )
    args = parser.parse_intermixed_args(argv)
    if args.top < 1:
        parser.error("--top must be >= 1")
    out = args.out.resolve() / args.scenario
    export_dir = args.export / args.scenario
    name = tune.study_name(args.algo, args.overrides)
    if args.committed:
        document = committed_verdict(export_dir, name)
    else:
        tune.restore_committed(out, name, export_dir)
        try:  # candidates train as the study's trials did, or the verdict compares nothing
            same_protocol(args.algo, args.scenario, out, name, args.overrides)
        except tune_identity.StudyRefused as error:
            print(f"error: [confirm] {error}", file=sys.stderr)
            return 2
        document = confirm(args.algo, args.scenario, args.top, out, export_dir, args.overrides)
    for row in document["candidates"]:
        shown = " / ".join(f"{score:.2f}" for score in row["confirm_scores"].values())
        study = "" if row["study_value"] is None else f" (study {row['study_value']:.2f})"
        print(f"[confirm] {row['label']:>10}{study}: {row['confirm_mean']:.2f} ({shown})")
    print(f"[confirm] winner: {document['winner']}")
    if not args.adopt and document["adopt"] and not document.get("adopted"):
        print(f"[confirm] not adopted yet: --adopt (with --committed: no retraining) makes it "
              f"the default; then retrain {args.algo}'s cells on {args.scenario}")  # fmt: skip
    if args.adopt:
        try:
            written = apply_verdict(document, export_dir)
        except rehome.RehomeRefused as error:
            print(f"error: [confirm] not adopted, nothing written: {error}", file=sys.stderr)
            return 2
        if written is None:
            print(f"[confirm] {args.algo} keeps its defaults on {args.scenario}")
        elif document["study"] != args.algo:  # the learner's own defaults are unchanged
            choice = tune.variant_choice(document["study"])
            print(f"[confirm] adopted: {written.relative_to(tune.ROOT)}; run it with "
                  f"algo={args.algo} hparams={choice} env={args.scenario}")  # fmt: skip
        else:
            print(f"[confirm] adopted: {written.relative_to(tune.ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
