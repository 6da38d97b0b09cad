"""Sweep report: results, the paper's Table 4 layout, rliable aggregates, figures, JSON.

    python -m benchmarks.report SWEEP_DIR [--out DIR] [--scenarios ...] [--algos ...]
                                [--n-uavs ...] [--seeds ...] [--last-evals 5]
                                [--reps 2000] [--focus podqn] [--absolute]
                                [--mixed-budgets]

Reads every run folder `SWEEP_DIR/<scenario>/<algo>/n<n_uavs>/seed<seed>/` (summary.json,
eval.csv; see `benchmarks.report.sweep_runs`) and writes the whole set below into a
staging folder swapped in at once (`benchmarks.report.output_set`: a killed report leaves
the previous set or the new one; files it does not write stay):

- `results.csv`: one row per finished run: its score (`last_*`: the mean of its last
  `--last-evals` evaluations, SPEC §7), its single final evaluation (`final_*`, what the
  paper reports), its best evaluation (`best_*`), the absolute metric (`absolute_*`:
  what the run measured at its end, or with `--absolute` re-evaluated for runs that
  predate that; see `benchmarks.report.absolute_metric`), the normalised score of each,
  budget, config fingerprint, versions.
- `table4.csv` / `table4.md`: the paper's Table 4 layout per scenario and UAV count
  (`benchmarks.report.table4`): mean, std, 95% CI, IQM over seeds; the paper's numbers beside
  the `paper` scenario.
- `summary.md`: a table per metric with a row per algorithm and a column per UAV count,
  per scenario; a learner's targets found marked where its CI excludes random's mean
  (`benchmarks.report.summary_table`; the README's lead tables).
- `aggregate.csv` / `aggregate.md`: the normalised score's IQM, mean, median and
  optimality gap per algorithm, per scenario and over all, and the probability of
  improvement of `--focus` over each other label, with 95% CIs (`benchmarks.report.aggregate`).
- `fig9_<scenario>.png`, `fig10_<scenario>.png`: training curves in the layout of the
  paper's Figures 9 and 10; `performance_profile.png`, `sample_efficiency.png`: rliable's
  figures of the normalised score (`benchmarks.report.aggregate_plots`).
- `marl_eval.json`: every run in marl-eval's JSON schema (`benchmarks.report.marl_eval`).
- `missing.txt`: expected runs with no folder ("missing"), not finished ("partial") or
  stopped by the trainer ("failed", with its reason); also listed on stderr.

Every statistic over seeds comes from rliable (`benchmarks.report.statistics`), seeded, so a
report is reproducible bit for bit. Normalised score of a run (SPEC §6):
`(x - random) / (best reference - random)` on targets found, with `random` and `best
reference` the cell means (of the same kind of number: score, final, best or absolute)
of the `random` entry and of the best reference policy in the same scenario and UAV
count (NaN when either is absent from the sweep, or when they are equal).

The runs of one cell must share one config fingerprint; a cell that mixes configs
raises `ReportError` naming two of its folders. All runs must share one budget, compared
by what it is (frames collected and the frames of every evaluation), not by its label;
`--mixed-budgets` accepts a mix on purpose. A finished run whose eval.csv / train.csv
fall short of its summary's frames is corrupt, and so is one whose summary's final or
best evaluation, episodes or updates disagree with eval.csv, or whose fingerprint is not
its config.yaml's (`benchmarks.report.run_checks`). All runs of one scenario label must
share one env config, the one the label names (`conf.scenario_label`). A `--last-evals`
beyond a run's evaluations is refused (the default takes all of them where it has fewer). Nothing is written before these checks
pass (missing.txt included). The expected grid is scenarios found x
algorithms (the registry's, plus any other label found) x UAV counts ({3, 4, 5} plus any
found) x every seed found. A corrupt run folder raises `CorruptRunError`; the CLI prints
it and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.report import statistics
from benchmarks.report.build import DEFAULT_LAST_EVALS, OUTPUT_FILES, build_report
from benchmarks.report.paper_numbers import ALGOS
from benchmarks.report.sweep_runs import ReportError


def _split(tokens: Sequence[str] | None, cast: type) -> list[Any] | None:
    """Values from '3 4 5' or '3,4,5' style arguments; None when the option was not given."""
    return [cast(v) for token in tokens for v in token.split(",") if v] if tokens else None


def _split_labels(tokens: Sequence[str] | None) -> list[str] | None:
    """Row labels from '--algos dqn,podqn@algo.front_end=linear,algo.recurrent=false': a
    comma also joins one label's overrides (its folder name), so a piece with `=` and no
    `@` continues the label before it instead of starting one."""
    if not tokens:
        return None
    labels: list[str] = []
    for token in tokens:
        for piece in filter(None, token.split(",")):
            if labels and "=" in piece and "@" not in piece and "@" in labels[-1]:
                labels[-1] += f",{piece}"
            else:
                labels.append(piece)
    return labels


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; returns the exit status (2 on a corrupt or empty sweep)."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.report", description=__doc__)
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument(
        "sweep_dir", type=Path, help="folder holding <scenario>/<algo>/n<k>/seed<s>/ runs"
    )
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: sweep_dir)")
    parser.add_argument("--scenarios", nargs="+", help="default: every scenario found")
    parser.add_argument("--algos", nargs="+", help=f"default: {' '.join(ALGOS)} and any found")
    parser.add_argument("--n-uavs", nargs="+", help="default: 3 4 5")
    parser.add_argument("--seeds", nargs="+", help="default: every seed found")
    parser.add_argument(
        "--last-evals",
        type=_positive_int,
        default=None,
        help=f"a run's score is the mean of its last K evaluations (default: "
        f"{DEFAULT_LAST_EVALS}, or all of a run's where it has fewer; a K larger than a "
        "run's evaluations is refused)",
    )
    parser.add_argument(
        "--reps",
        type=_positive_int,
        default=statistics.DEFAULT_REPS,
        help="bootstrap resamples per confidence interval (default: %(default)s)",
    )
    parser.add_argument(
        "--focus", default="podqn", help="probability of improvement of this label over others"
    )
    parser.add_argument(
        "--absolute",
        action="store_true",
        help="re-evaluate each run's final checkpoint on 10x its evaluation episodes "
        "(cached in the output folder; see benchmarks.report.absolute_metric)",
    )
    parser.add_argument(
        "--animations", action="store_true", help="also animations/<scenario>_<algo>_n<n>.gif"
    )
    parser.add_argument(
        "--mixed-budgets",
        action="store_true",
        help="put runs of different budgets (frames or evaluation schedule) in one table; "
        "refused by default",
    )
    args = parser.parse_args(argv)
    try:
        n_uavs, seeds = _split(args.n_uavs, int), _split(args.seeds, int)
    except ValueError as error:
        parser.error(f"--n-uavs and --seeds take integers ({error})")
    try:
        report = build_report(
            args.sweep_dir,
            args.out,
            _split_labels(args.algos),
            n_uavs,
            seeds,
            _split(args.scenarios, str),
            last_evals=args.last_evals,
            reps=args.reps,
            focus=args.focus,
            absolute=args.absolute,
            mixed_budgets=args.mixed_budgets,
        )
    except ReportError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(report.markdown, end="")
    print(f"\nwrote {', '.join(OUTPUT_FILES)} to {report.out_dir}")
    if args.animations:  # one GIF per algorithm of the headline scenario, first seed
        from benchmarks.replay import animate_sweep

        animate_sweep(args.sweep_dir, report.out_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
