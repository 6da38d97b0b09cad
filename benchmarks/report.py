"""Sweep report: results.csv, the paper's Table 4 layout per scenario, Figures 9 and 10.

    python -m benchmarks.report SWEEP_DIR [--out DIR] [--scenarios ...] [--algos ...]
                                [--n-uavs ...] [--seeds ...]

Reads every run folder `SWEEP_DIR/<scenario>/<algo>/n<n_uavs>/seed<seed>/` (summary.json,
eval.csv; see `benchmarks.sweep_runs`) and writes, each atomically:

- `results.csv`: one row per finished run (scenario, algorithm label, final and best
  metrics, the normalised score, budget, config fingerprint, versions).
- `table4.csv`: a row per (scenario, n_uavs, metric, statistic), a column per algorithm
  label, where statistic is one of `STATISTICS` over seeds of each run's final
  evaluation: mean; sample std (ddof=1, empty with one seed); a 95% percentile-bootstrap
  CI of the mean (seeds resampled within the cell); the IQM; the seed count; the paper's
  number (scenario `paper` only). Metrics: `normalised_score`, then `METRICS`.
- `table4.md`: the same as Markdown, one table per scenario and UAV count; printed too.
- `fig9_<scenario>.png`, `fig10_<scenario>.png`: training curves in the layout of the
  paper's Figures 9 and 10; non-learning entries dashed.
- `missing.txt`: expected runs with no folder ("missing") or not finished ("partial").

Normalised score of a run (SPEC §6): `(x - random) / (best reference - random)` on
targets found, with `random` and `best reference` the cell means of the `random` entry
and of the best reference policy in the same scenario and UAV count (NaN when either is
absent from the sweep, or when they are equal).

The runs of one cell must share one config fingerprint; a cell that mixes configs
raises `ReportError` naming two of its folders. The expected grid is scenarios found x
algorithms (the registry's, plus any other label found) x UAV counts ({3, 4, 5} plus any
found) x every seed found. A corrupt run folder raises `CorruptRunError`; the CLI prints
it and exits 2.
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

from algos.registry import REFERENCES
from algos.run_folder import METRICS, atomic_write_bytes
from benchmarks.paper_numbers import (
    ALGOS,
    COMPARABILITY_NOTE,
    N_UAVS,
    PAPER_SCENARIO,
    display_name,
    paper_value,
)
from benchmarks.sweep_runs import (
    REQUIRED_VERSIONS,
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
IDENTITY_FIELDS = ("scenario", "algo", "n_uavs", "seed", "budget", "fingerprint")
PROGRESS_FIELDS = ("frames", "episodes", "updates", "wall_time_s", "device")
NORMALISED = "normalised_score"
TABLE_METRICS = (NORMALISED, *METRICS)
OUTPUT_FILES = (
    "results.csv",
    "table4.csv",
    "table4.md",
    "fig9_<scenario>.png",
    "fig10_<scenario>.png",
    "missing.txt",
)
RESULT_COLUMNS = (
    *IDENTITY_FIELDS,
    *(f"{group}_{m}" for group in ("final", "best") for m in METRICS),
    f"final_{NORMALISED}",
    *PROGRESS_FIELDS,
    *(f"{v}_version" for v in (*REQUIRED_VERSIONS, *OPTIONAL_VERSIONS)),
)


def results_frame(runs: Iterable[FinishedRun]) -> pd.DataFrame:
    """One row per finished run, columns `RESULT_COLUMNS` (labels from the folders)."""
    rows = []
    for run in runs:
        s = run.summary
        row: dict[str, Any] = {k: s.get(k) for k in IDENTITY_FIELDS}
        row |= {"scenario": run.key.scenario, "algo": run.key.algo}
        for group in ("final", "best"):
            row |= {f"{group}_{m}": float(s[group].get(m, math.nan)) for m in METRICS}
        row |= {k: s[k] for k in PROGRESS_FIELDS}
        for package in (*REQUIRED_VERSIONS, *OPTIONAL_VERSIONS):
            row[f"{package}_version"] = s["versions"].get(package, "")
        rows.append(row)
    frame = pd.DataFrame(rows, columns=list(RESULT_COLUMNS))
    frame[f"final_{NORMALISED}"] = normalised_scores(frame)
    return frame


def normalisers(results: pd.DataFrame) -> dict[tuple[str, int], tuple[float, float]]:
    """(scenario, n_uavs) -> (random's mean, the best reference's mean) of final targets."""
    means = results.groupby(["scenario", "n_uavs", "algo"])["final_targets_found"].mean()
    bounds = {}
    for (scenario, n), cell in means.groupby(level=[0, 1]):
        by_algo = cell.droplevel([0, 1])
        references = by_algo[by_algo.index.isin(REFERENCES)]
        if "random" in by_algo.index and len(references):
            bounds[(scenario, n)] = (float(by_algo["random"]), float(references.max()))
    return bounds


def normalised_scores(results: pd.DataFrame) -> pd.Series:
    """Each run's `(targets - random) / (best reference - random)` in its scenario and n."""
    bounds = normalisers(results)

    def score(row: pd.Series) -> float:
        low, high = bounds.get((row["scenario"], row["n_uavs"]), (math.nan, math.nan))
        if not high - low > 0:
            return math.nan
        return (row["final_targets_found"] - low) / (high - low)

    if results.empty:
        return pd.Series(dtype=float)
    return results.apply(score, axis=1).astype(float)


def check_fingerprints(runs: Sequence[FinishedRun]) -> None:
    """Refuse to average runs of one cell that were trained with different configs."""
    first: dict[tuple[str, str, int], FinishedRun] = {}
    for run in runs:
        seen = first.setdefault(run.key.cell, run)
        if seen.summary["fingerprint"] != run.summary["fingerprint"]:
            raise ReportError(
                f"cell {'/'.join(map(str, run.key.cell))} mixes configs: {seen.path} has "
                f"fingerprint {seen.summary['fingerprint']}, {run.path} has "
                f"{run.summary['fingerprint']}; re-run one of them, or report them apart"
            )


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
    results: pd.DataFrame, scenarios: Sequence[str], algos: Sequence[str], n_uavs: Sequence[int]
) -> pd.DataFrame:
    """Table 4 layout: a row per (scenario, n_uavs, metric, statistic), a column per algo."""
    rows = []
    for scenario in scenarios:
        in_scenario = results[results["scenario"] == scenario]
        for n in n_uavs:
            for metric in TABLE_METRICS:
                cells = {}
                for algo in algos:
                    chosen = in_scenario[
                        (in_scenario["algo"] == algo) & (in_scenario["n_uavs"] == n)
                    ]
                    values = chosen[f"final_{metric}"].dropna().to_numpy()
                    cells[algo] = cell_statistics(values)
                    cells[algo]["paper"] = (
                        paper_value(metric, n, algo) if scenario == PAPER_SCENARIO else None
                    )
                for statistic in STATISTICS:
                    row = {"scenario": scenario, "n_uavs": n, "metric": metric}
                    row["statistic"] = statistic
                    rows.append(row | {algo: cells[algo][statistic] for algo in algos})
    columns = ["scenario", "n_uavs", "metric", "statistic", *algos]
    table = pd.DataFrame(rows, columns=columns, dtype=object)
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


def table4_markdown(
    table: pd.DataFrame, scenarios: Sequence[str], algos: Sequence[str], n_uavs: Sequence[int]
) -> str:
    """Table 4 as Markdown: one table per scenario and UAV count (the paper beside `paper`)."""
    lines = [
        "## Final greedy evaluation per scenario",
        "",
        "Mean ± std [95% bootstrap CI of the mean] over seeds of each run's final "
        "evaluation. With one seed, std is n/a and the CI is the value. Normalised score: "
        "(targets - random) / (best reference - random) in the same scenario and UAV count. "
        "Best mean targets found per table in bold.",
    ]
    indexed = table.set_index(["scenario", "n_uavs", "metric", "statistic"]).sort_index()
    for scenario in scenarios:
        paper = scenario == PAPER_SCENARIO
        for n in n_uavs:
            if not any(indexed.loc[(scenario, n, "targets_found", "n_seeds"), list(algos)]):
                continue  # nothing ran for this UAV count in this scenario
            header = ["Algorithm", "Normalised score", "Targets found"]
            header += ["Paper"] if paper else []
            header += ["Episode reward"] + (["Paper"] if paper else []) + ["Success rate", "Seeds"]
            lines += ["", f"### {scenario}: {n} UAVs", ""]
            if paper:
                lines += [COMPARABILITY_NOTE, ""]
            lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            cell = {m: indexed.loc[(scenario, n, m)] for m in TABLE_METRICS}
            means = cell["targets_found"].loc["mean", list(algos)].dropna()
            best = means.astype(float).idxmax() if len(means) else None
            for algo in algos:
                if not cell["targets_found"].loc["n_seeds", algo] and not (
                    paper and paper_value("targets_found", n, algo) is not None
                ):
                    continue  # neither our runs nor the paper's number to show
                targets = _format_cell(cell["targets_found"][algo], 2)
                columns = [display_name(algo), _format_cell(cell[NORMALISED][algo], 2)]
                columns.append(f"**{targets}**" if algo == best else targets)
                if paper:
                    columns.append(_paper_text("targets_found", n, algo))
                columns.append(_format_cell(cell["episode_reward"][algo], 1))
                if paper:
                    columns.append(_paper_text("episode_reward", n, algo))
                columns.append(_format_cell(cell["success_rate"][algo], 2))
                columns.append(str(cell["targets_found"].loc["n_seeds", algo]))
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
    scenarios: Sequence[str] | None = None,
) -> Report:
    """Read the sweep, write every output into `out_dir` (default: the sweep folder)."""
    from benchmarks import plots  # matplotlib only once there is something to draw

    sweep_dir = Path(sweep_dir)
    out_dir = Path(out_dir) if out_dir is not None else sweep_dir
    runs = discover_runs(sweep_dir)
    scenarios = list(scenarios or sorted({r.key.scenario for r in runs}))
    algos = list(algos or _with_extras(ALGOS, (r.key.algo for r in runs)))
    n_uavs = list(n_uavs or _with_extras(N_UAVS, (r.key.n_uavs for r in runs)))
    runs = [
        r
        for r in runs
        if r.key.scenario in scenarios and r.key.algo in algos and r.key.n_uavs in n_uavs
    ]
    seeds = sorted(seeds or {r.key.seed for r in runs})
    runs = [r for r in runs if r.key.seed in seeds]
    by_key = {r.key: r for r in runs}
    grid = [
        RunKey(scenario, a, n, s)
        for scenario in scenarios
        for n in n_uavs
        for a in algos
        for s in seeds
    ]
    finished = [by_key[k] for k in grid if isinstance(by_key.get(k), FinishedRun)]
    not_finished = [
        f"partial  {k.name}  {run.reason}"
        if isinstance(run, PartialRun)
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
    check_fingerprints(finished)
    budgets = sorted({r.summary["budget"] for r in finished})
    if len(budgets) > 1:
        print(f"warning: the sweep mixes budgets {', '.join(budgets)}", file=sys.stderr)

    results = results_frame(finished)
    table4 = table4_frame(results, scenarios, algos, n_uavs)
    markdown = table4_markdown(table4, scenarios, algos, n_uavs)
    atomic_write_bytes(out_dir / "results.csv", _csv_bytes(results))
    atomic_write_bytes(out_dir / "table4.csv", _csv_bytes(table4))
    atomic_write_bytes(out_dir / "table4.md", markdown.encode("utf-8"))
    for scenario in scenarios:
        curves: dict[tuple[str, int], list[pd.DataFrame]] = {}
        for run in finished:
            if run.key.scenario == scenario:
                curves.setdefault((run.key.algo, run.key.n_uavs), []).append(run.curve)
        if not curves:
            continue
        title = f"{scenario}, budget {', '.join(budgets)}"
        fig9 = plots.render_fig9(curves, algos, n_uavs, title)
        atomic_write_bytes(out_dir / f"fig9_{scenario}.png", fig9)
        atomic_write_bytes(
            out_dir / f"fig10_{scenario}.png", plots.render_fig10(curves, n_uavs, title)
        )
    return Report(out_dir, markdown, results, table4, not_finished)


def _split(tokens: Sequence[str] | None, cast: type) -> list[Any] | None:
    """Values from '3 4 5' or '3,4,5' style arguments; None when the option was not given."""
    return [cast(v) for token in tokens for v in token.split(",") if v] if tokens else None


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
        "--animations", action="store_true", help="also animations/<scenario>_<algo>_n<n>.gif"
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
            _split(args.algos, str),
            n_uavs,
            seeds,
            _split(args.scenarios, str),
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
