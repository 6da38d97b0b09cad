"""Sweep report: results.csv, the paper's Table 4 layout, and Figures 9 and 10 (SPEC §4).

    python -m benchmarks.report SWEEP_DIR [--out DIR] [--algos ...] [--n-uavs ...] [--seeds ...]

Reads every run folder `SWEEP_DIR/<algo>/n<n_uavs>/seed<seed>/` (summary.json, eval.csv)
and writes, each atomically (temp file in the same folder, then `os.replace`):

- `results.csv`: one row per finished run (final and best metrics, budget, versions).
- `table4.csv`: a row per (n_uavs, metric, statistic), a column per algorithm, where
  statistic is one of `STATISTICS`. Statistics are over seeds of each run's *final*
  evaluation (`summary.json["final"]`): mean; sample std (ddof=1, empty with one
  seed); a 95% percentile-bootstrap CI of the mean, resampling seeds within the cell
  (each (algo, n_uavs) cell is its own stratum; with one seed, or identical seeds, the CI
  collapses to the value); the IQM (`scipy.stats.trim_mean(x, 0.25)`, the plain mean
  below 4 seeds); the seed count; the paper's number where Table 4 has one.
- `table4.md`: the same as Markdown, ours beside the paper's; also printed to stdout.
- `fig9.png`, `fig10.png`: training curves in the layout of the paper's Figures 9 and 10.
- `missing.txt`: expected runs with no folder ("missing"), not finished ("partial") or
  stopped by the trainer ("failed", with its reason);
  they are also listed on stderr, and their cells are left empty.

The expected grid is algos x n_uavs x seeds: by default the paper's 7 algorithms and
{3, 4, 5} UAVs (plus any other algorithm or UAV count found) and every seed found.
A corrupt run folder raises `CorruptRunError`; the CLI prints it and exits 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from algos.run_folder import METRICS, atomic_write_bytes
from benchmarks.paper_numbers import ALGOS, COMPARABILITY_NOTE, N_UAVS, display_name, paper_value
from benchmarks.sweep_runs import (
    REQUIRED_VERSIONS,
    FailedRun,
    FinishedRun,
    PartialRun,
    ReportError,
    RunKey,
    discover_runs,
)

STATISTICS = ("mean", "std", "ci_low", "ci_high", "iqm", "n_seeds", "paper")
CONFIDENCE_LEVEL = 0.95
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 74  # fixed, so a report is reproducible bit for bit
OPTIONAL_VERSIONS = ("python", "uav_search_bench")
IDENTITY_FIELDS = ("algo", "n_uavs", "seed", "budget")
PROGRESS_FIELDS = ("frames", "episodes", "updates", "wall_time_s", "device")
OUTPUT_FILES = ("results.csv", "table4.csv", "table4.md", "fig9.png", "fig10.png", "missing.txt")
RESULT_COLUMNS = (
    *IDENTITY_FIELDS,
    *(f"{group}_{m}" for group in ("final", "best") for m in METRICS),
    *PROGRESS_FIELDS,
    *(f"{v}_version" for v in (*REQUIRED_VERSIONS, *OPTIONAL_VERSIONS)),
)


def results_frame(runs: Iterable[FinishedRun]) -> pd.DataFrame:
    """One row per finished run, columns `RESULT_COLUMNS`."""
    rows = []
    for run in runs:
        s = run.summary
        row: dict[str, Any] = {k: s[k] for k in IDENTITY_FIELDS}
        for group in ("final", "best"):
            row |= {f"{group}_{m}": float(s[group][m]) for m in METRICS}
        row |= {k: s[k] for k in PROGRESS_FIELDS}
        for package in (*REQUIRED_VERSIONS, *OPTIONAL_VERSIONS):
            row[f"{package}_version"] = s["versions"].get(package, "")
        rows.append(row)
    return pd.DataFrame(rows, columns=list(RESULT_COLUMNS))


def bootstrap_mean_ci(
    values: np.ndarray, axis: int = 0, n_resamples: int = BOOTSTRAP_RESAMPLES
) -> tuple[np.ndarray, np.ndarray]:
    """95% percentile-bootstrap CI of the mean along `axis` (seeds), with a fixed seed.

    Fewer than two samples, or identical samples, give a zero-width interval at the value.
    """
    values = np.asarray(values, dtype=float)
    if values.shape[axis] < 2:
        point = values.mean(axis=axis)
        return point, point
    result = stats.bootstrap(
        (values,),
        np.mean,
        axis=axis,
        confidence_level=CONFIDENCE_LEVEL,
        n_resamples=n_resamples,
        method="percentile",
        rng=np.random.default_rng(BOOTSTRAP_SEED),
    )
    low, high = result.confidence_interval
    # The bootstrap of a constant is exact; pin it so float noise cannot leak in.
    constant = np.ptp(values, axis=axis) == 0
    point = values.mean(axis=axis)
    return np.where(constant, point, low), np.where(constant, point, high)


def cell_statistics(values: Sequence[float]) -> dict[str, float | int]:
    """mean, std (ddof=1), ci_low, ci_high, iqm, n_seeds of one cell; NaN where undefined."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        nan = math.nan
        return {"mean": nan, "std": nan, "ci_low": nan, "ci_high": nan, "iqm": nan, "n_seeds": 0}
    low, high = bootstrap_mean_ci(x)
    return {
        "mean": float(x.mean()),
        "std": float(x.std(ddof=1)) if x.size > 1 else math.nan,
        "ci_low": float(low),
        "ci_high": float(high),
        "iqm": float(stats.trim_mean(x, 0.25)),
        "n_seeds": int(x.size),
    }


def table4_frame(
    results: pd.DataFrame, algos: Sequence[str], n_uavs: Sequence[int]
) -> pd.DataFrame:
    """Table 4 layout: a row per (n_uavs, metric, statistic), a column per algorithm."""
    rows = []
    for n in n_uavs:
        for metric in METRICS:
            cells = {}
            for algo in algos:
                chosen = results[(results["algo"] == algo) & (results["n_uavs"] == n)]
                cells[algo] = cell_statistics(chosen[f"final_{metric}"].to_numpy())
                cells[algo]["paper"] = paper_value(metric, n, algo)
            for statistic in STATISTICS:
                row = {"n_uavs": n, "metric": metric, "statistic": statistic}
                rows.append(row | {algo: cells[algo][statistic] for algo in algos})
    table = pd.DataFrame(rows, columns=["n_uavs", "metric", "statistic", *algos], dtype=object)
    return table.where(table.notna(), None)  # None (not NaN) marks an undefined statistic


def _format_cell(stats_of: dict[str, Any], digits: int) -> str:
    """'mean ± std [ci_low, ci_high]' of one cell, or an em dash if it has no runs."""
    if not stats_of["n_seeds"]:
        return "—"
    mean, std, low, high = (stats_of[k] for k in ("mean", "std", "ci_low", "ci_high"))
    std_text = "n/a" if std is None else f"{std:.{digits}f}"
    return f"{mean:.{digits}f} ± {std_text} [{low:.{digits}f}, {high:.{digits}f}]"


def _paper_text(metric: str, n: int, algo: str) -> str:
    """The paper's value as printed, or an em dash where it has none."""
    value = paper_value(metric, n, algo)
    return "—" if value is None else f"{value:g}"


def table4_markdown(table: pd.DataFrame, algos: Sequence[str], n_uavs: Sequence[int]) -> str:
    """Table 4 as Markdown: one table per UAV count, ours beside the paper's number."""
    lines = [
        "## Table 4: final greedy evaluation, ours vs the paper",
        "",
        "Ours: mean ± std [95% bootstrap CI of the mean] over seeds of each run's final "
        "evaluation (20 greedy episodes). With one seed, std is n/a and the CI is the value.",
        f"{COMPARABILITY_NOTE} Best mean targets found per UAV count in bold.",
    ]
    indexed = table.set_index(["n_uavs", "metric", "statistic"]).sort_index()
    for n in n_uavs:
        header = (
            "| Algorithm | Targets found | Paper | Episode reward | Paper | Success rate | Seeds |"
        )
        lines += ["", f"### {n} UAVs", "", header, "|" + "---|" * 7]
        cell = {m: indexed.loc[(n, m)] for m in METRICS}  # statistic x algo, per metric
        means = cell["targets_found"].loc["mean", list(algos)].dropna()
        best = means.astype(float).idxmax() if len(means) else None
        for algo in algos:
            targets = _format_cell(cell["targets_found"][algo], 2)
            columns = [
                display_name(algo),
                f"**{targets}**" if algo == best else targets,
                _paper_text("targets_found", n, algo),
                _format_cell(cell["episode_reward"][algo], 1),
                _paper_text("episode_reward", n, algo),
                _format_cell(cell["success_rate"][algo], 2),
                str(cell["targets_found"].loc["n_seeds", algo]),
            ]
            lines.append("| " + " | ".join(columns) + " |")
    return "\n".join(lines) + "\n"


def _csv_bytes(frame: pd.DataFrame) -> bytes:
    """A frame as CSV (missing values as empty cells)."""
    return frame.to_csv(index=False, na_rep="").encode("utf-8")


@dataclass(frozen=True)
class Report:
    """What `build_report` wrote and found."""

    out_dir: Path
    markdown: str
    results: pd.DataFrame
    table4: pd.DataFrame
    not_finished: list[str]


def _with_extras(defaults: Sequence[Any], seen: Iterable[Any]) -> list[Any]:
    """`defaults`, then any value seen in the sweep that is not among them (sorted)."""
    return [*defaults, *sorted(set(seen) - set(defaults))]


def build_report(
    sweep_dir: Path,
    out_dir: Path | None = None,
    algos: Sequence[str] | None = None,
    n_uavs: Sequence[int] | None = None,
    seeds: Sequence[int] | None = None,
) -> Report:
    """Read the sweep, write every output into `out_dir` (default: the sweep folder)."""
    from benchmarks import plots  # matplotlib only once there is something to draw

    sweep_dir = Path(sweep_dir)
    out_dir = Path(out_dir) if out_dir is not None else sweep_dir
    runs = discover_runs(sweep_dir)
    algos = list(algos or _with_extras(ALGOS, (r.key.algo for r in runs)))
    n_uavs = list(n_uavs or _with_extras(N_UAVS, (r.key.n_uavs for r in runs)))
    runs = [r for r in runs if r.key.algo in algos and r.key.n_uavs in n_uavs]
    seeds = sorted(seeds or {r.key.seed for r in runs})
    runs = [r for r in runs if r.key.seed in seeds]
    by_key = {r.key: r for r in runs}
    grid = [RunKey(a, n, s) for n in n_uavs for a in algos for s in seeds]
    finished = [by_key[k] for k in grid if isinstance(by_key.get(k), FinishedRun)]
    not_finished = [
        f"partial  {k.name}  {run.reason}"
        if isinstance(run, PartialRun)
        else f"failed  {k.name}  {run.reason}"
        if isinstance(run, FailedRun)
        else f"missing  {k.name}  no run folder"
        for k in grid
        if not isinstance(run := by_key.get(k), FinishedRun)
    ]
    for line in not_finished:
        print(line, file=sys.stderr)
    if not_finished:
        print(f"{len(not_finished)} of {len(grid)} expected runs not finished", file=sys.stderr)
    header = (
        f"# {len(not_finished)} of {len(grid)} expected runs not finished (status  run  reason)\n"
    )
    atomic_write_bytes(
        out_dir / "missing.txt", (header + "".join(f"{x}\n" for x in not_finished)).encode()
    )
    if not finished:
        raise ReportError(f"no finished runs under {sweep_dir} for the requested grid")
    budgets = sorted({r.summary["budget"] for r in finished})
    if len(budgets) > 1:
        print(f"warning: the sweep mixes budgets {', '.join(budgets)}", file=sys.stderr)

    results = results_frame(finished)
    table4 = table4_frame(results, algos, n_uavs)
    markdown = table4_markdown(table4, algos, n_uavs)
    curves: dict[tuple[str, int], list[pd.DataFrame]] = {}
    for run in finished:
        curves.setdefault((run.key.algo, run.key.n_uavs), []).append(run.curve)
    atomic_write_bytes(out_dir / "results.csv", _csv_bytes(results))
    atomic_write_bytes(out_dir / "table4.csv", _csv_bytes(table4))
    atomic_write_bytes(out_dir / "table4.md", markdown.encode("utf-8"))
    atomic_write_bytes(out_dir / "fig9.png", plots.render_fig9(curves, algos, n_uavs))
    atomic_write_bytes(out_dir / "fig10.png", plots.render_fig10(curves, n_uavs))
    return Report(out_dir, markdown, results, table4, not_finished)


def _split(tokens: Sequence[str] | None, cast: type) -> list[Any] | None:
    """Values from '3 4 5' or '3,4,5' style arguments; None when the option was not given."""
    return [cast(v) for token in tokens for v in token.split(",") if v] if tokens else None


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; returns the exit status (2 on a corrupt or empty sweep)."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.report", description=__doc__)
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("sweep_dir", type=Path, help="folder holding <algo>/n<k>/seed<s>/ runs")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: sweep_dir)")
    parser.add_argument("--algos", nargs="+", help=f"default: {' '.join(ALGOS)}")
    parser.add_argument("--n-uavs", nargs="+", help="default: 3 4 5")
    parser.add_argument("--seeds", nargs="+", help="default: every seed found")
    args = parser.parse_args(argv)
    try:
        n_uavs, seeds = _split(args.n_uavs, int), _split(args.seeds, int)
    except ValueError as error:
        parser.error(f"--n-uavs and --seeds take integers ({error})")
    try:
        report = build_report(args.sweep_dir, args.out, _split(args.algos, str), n_uavs, seeds)
    except ReportError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(report.markdown, end="")
    print(f"\nwrote {', '.join(OUTPUT_FILES)} to {report.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
