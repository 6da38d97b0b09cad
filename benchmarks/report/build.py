"""The report's assembly: the requested grid's runs, the checks before they are averaged,
and the output set written whole into a staging folder and swapped in (`output_set`; what
each file holds, and the command line: `benchmarks.report.cli`)."""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from algos.registry import REFERENCES
from algos.training.run_folder import METRICS, atomic_write_bytes
from benchmarks.report import aggregate as aggregates
from benchmarks.report import compute, marl_eval, output_set, statistics
from benchmarks.report.paper_numbers import ALGOS, N_UAVS
from benchmarks.report.summary_table import summary_markdown
from benchmarks.report.sweep_runs import (
    REQUIRED_VERSIONS,
    FailedRun,
    FinishedRun,
    PartialRun,
    ReportError,
    RunKey,
    check_budgets,
    check_fingerprints,
    check_scenarios,
    discover_runs,
    targets_per_scenario,
)
from benchmarks.report.table4 import EVALUATIONS, NORMALISED, table4_frame, table4_markdown
from conf.run_identity import canonical_label

DEFAULT_LAST_EVALS = 5  # SPEC §7: a cell's score is the mean of its last 5 evaluations
OPTIONAL_VERSIONS = ("python", "uav_search_bench")
IDENTITY_FIELDS = ("scenario", "algo", "n_uavs", "seed", "budget", "fingerprint")
PROGRESS_FIELDS = ("frames", "episodes", "updates", "wall_time_s", "device")
# Where a run trained (summary.json "machine"; empty for runs written before it existed).
MACHINE_FIELDS = ("cpu", "cpu_capability", "blas")
OUTPUT_FILES = (
    "results.csv",
    "table4.csv",
    "table4.md",
    "summary.md",
    "aggregate.csv",
    "aggregate.md",
    "fig9_<scenario>.png",
    "fig10_<scenario>.png",
    "performance_profile.png",
    "sample_efficiency.png",
    "score_vs_compute.csv",
    "score_vs_compute.md",
    "score_vs_compute_<scenario>.png",
    marl_eval.FILE_NAME,
    "missing.txt",
)
RESULT_COLUMNS = (
    *IDENTITY_FIELDS,
    "last_evals",
    *(f"{group}_{m}" for group in EVALUATIONS for m in METRICS),
    *(f"{group}_{NORMALISED}" for group in EVALUATIONS),
    *PROGRESS_FIELDS,
    *(f"{v}_version" for v in (*REQUIRED_VERSIONS, *OPTIONAL_VERSIONS)),
    *(f"machine_{field}" for field in MACHINE_FIELDS),
)


def results_frame(
    runs: Iterable[FinishedRun],
    last_evals: int = DEFAULT_LAST_EVALS,
    absolute: Mapping[RunKey, Mapping[str, float]] | None = None,
) -> pd.DataFrame:
    """One row per finished run, columns `RESULT_COLUMNS` (labels from the folders).

    `last_*` is the mean of the run's last `last_evals` rows of eval.csv (all of them if
    it has fewer; `last_evals` records how many); `absolute_*` is NaN without `absolute`.
    """
    rows = []
    for run in runs:
        s = run.summary
        row: dict[str, Any] = {k: s.get(k) for k in IDENTITY_FIELDS}
        row |= {"scenario": run.key.scenario, "algo": run.key.algo}
        tail = run.curve.tail(last_evals)
        row["last_evals"] = len(tail)
        row |= {f"last_{m}": float(tail[m].mean()) for m in METRICS}
        for group in ("final", "best"):
            row |= {f"{group}_{m}": float(s[group].get(m, math.nan)) for m in METRICS}
        measured = (absolute or {}).get(run.key, {})
        row |= {f"absolute_{m}": float(measured.get(m, math.nan)) for m in METRICS}
        row |= {k: s[k] for k in PROGRESS_FIELDS}
        for package in (*REQUIRED_VERSIONS, *OPTIONAL_VERSIONS):
            row[f"{package}_version"] = s["versions"].get(package, "")
        for field in MACHINE_FIELDS:
            row[f"machine_{field}"] = s.get("machine", {}).get(field, "")
        rows.append(row)
    frame = pd.DataFrame(rows, columns=list(RESULT_COLUMNS))
    for group in EVALUATIONS:
        frame[f"{group}_{NORMALISED}"] = normalised_scores(frame, group)
    return frame


def normalisers(
    results: pd.DataFrame, group: str = "last"
) -> dict[tuple[str, int], tuple[float, float]]:
    """(scenario, n_uavs) -> (random's mean, the best reference's mean) of targets found."""
    means = results.groupby(["scenario", "n_uavs", "algo"])[f"{group}_targets_found"].mean()
    bounds = {}
    for (scenario, n), cell in means.groupby(level=[0, 1]):
        by_algo = cell.droplevel([0, 1])
        references = by_algo[by_algo.index.isin(REFERENCES)].dropna()
        if "random" in by_algo.index and len(references):
            bounds[(scenario, n)] = (float(by_algo["random"]), float(references.max()))
    return bounds


def normalised_scores(results: pd.DataFrame, group: str = "last") -> pd.Series:
    """Each run's `(targets - random) / (best reference - random)` in its scenario and n."""
    bounds = normalisers(results, group)

    def score(row: pd.Series) -> float:
        low, high = bounds.get((row["scenario"], row["n_uavs"]), (math.nan, math.nan))
        if not high - low > 0:
            return math.nan
        return (row[f"{group}_targets_found"] - low) / (high - low)

    if results.empty:
        return pd.Series(dtype=float)
    return results.apply(score, axis=1).astype(float)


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
    aggregate: pd.DataFrame
    not_finished: list[str]


def _with_extras(defaults: Sequence[Any], seen: Iterable[Any]) -> list[Any]:
    """`defaults`, then any value seen in the sweep that is not among them (sorted)."""
    return [*defaults, *sorted(set(seen) - set(defaults))]


def _select(
    sweep_dir: Path,
    out_dir: Path,
    algos: Sequence[str] | None,
    n_uavs: Sequence[int] | None,
    seeds: Sequence[int] | None,
    scenarios: Sequence[str] | None,
) -> tuple[list[FinishedRun], list[str], list[str], list[int], list[str]]:
    """The requested grid's finished runs, and missing.txt written for the rest."""
    runs = discover_runs(sweep_dir)
    scenarios = list(scenarios or sorted({r.key.scenario for r in runs}))
    # The default algorithms and UAV counts come from the requested scenarios' runs only:
    # `large`'s 10- and 20-UAV cells in the same folder are not missing from `unknown`.
    runs = [r for r in runs if r.key.scenario in scenarios]
    labels_with_runs = {r.key.algo for r in runs if isinstance(r, FinishedRun)}
    algos = (
        [canonical_label(a) for a in algos]
        if algos
        else _with_extras(ALGOS, (r.key.algo for r in runs))
    )
    n_uavs = list(n_uavs or _with_extras(N_UAVS, (r.key.n_uavs for r in runs)))
    runs = [r for r in runs if r.key.algo in algos and r.key.n_uavs in n_uavs]
    seeds = sorted(seeds or {r.key.seed for r in runs})
    by_key = {r.key: r for r in runs if r.key.seed in seeds}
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
    if not finished:
        raise ReportError(f"no finished runs under {sweep_dir} for the requested grid")
    # A registry entry without runs is a row of missing cells; a variant label without
    # any is most likely a typo, and its table column would not exist.
    reported = {r.key.algo for r in finished}
    unrun = [a for a in algos if "@" in a and a not in reported]
    if unrun:
        found = sorted(label for label in labels_with_runs if "@" in label)
        raise ReportError(
            f"--algos: no finished run of {unrun} under {sweep_dir} for the requested grid; "
            f"variant labels with runs there: {found}"
        )
    return finished, not_finished, scenarios, n_uavs, algos


def check_last_evals(runs: Sequence[FinishedRun], last_evals: int) -> None:
    """Refuse a `--last-evals` that a run cannot give: its score would silently average
    fewer evaluations than asked, the untrained frame-0 one among them."""
    short = min(runs, key=lambda run: len(run.curve))
    if len(short.curve) < last_evals:
        raise ReportError(
            f"--last-evals {last_evals}: run {short.path} has only {len(short.curve)} "
            f"evaluations (frame 0 included); pass --last-evals {len(short.curve)} or fewer"
        )


def write_missing(out_dir: Path, not_finished: Sequence[str], expected: int) -> None:
    """missing.txt: the expected runs that are not finished, with why."""
    header = (
        f"# {len(not_finished)} of {expected} expected runs not finished (status  run  reason)\n"
    )
    text = header + "".join(f"{line}\n" for line in not_finished)
    atomic_write_bytes(out_dir / "missing.txt", text.encode())


def build_report(
    sweep_dir: Path,
    out_dir: Path | None = None,
    algos: Sequence[str] | None = None,
    n_uavs: Sequence[int] | None = None,
    seeds: Sequence[int] | None = None,
    scenarios: Sequence[str] | None = None,
    *,
    last_evals: int | None = None,
    reps: int = statistics.DEFAULT_REPS,
    focus: str = "podqn",
    absolute: bool = False,
    mixed_budgets: bool = False,
) -> Report:
    """Read the sweep, write every output into `out_dir` (default: the sweep folder).

    `last_evals` None is the default (`DEFAULT_LAST_EVALS`, all of a run's evaluations
    where it has fewer, as a smoke budget's 3); a number asked for is refused where a run
    has fewer evaluations (`check_last_evals`)."""
    from benchmarks.report import (  # matplotlib once there is something to draw
        aggregate_plots,
        plots,
    )

    sweep_dir = Path(sweep_dir)
    out_dir = Path(out_dir) if out_dir is not None else sweep_dir
    finished, not_finished, scenarios, n_uavs, algos = _select(
        sweep_dir, out_dir, algos, n_uavs, seeds, scenarios
    )
    check_fingerprints(finished)
    check_scenarios(finished)
    if last_evals is None:
        last_evals = DEFAULT_LAST_EVALS
    else:
        check_last_evals(finished, last_evals)
    if mixed_budgets:
        print("warning: --mixed-budgets: runs of different budgets share tables", file=sys.stderr)
    else:
        check_budgets(finished)
    budgets = sorted({r.summary["budget"] for r in finished})
    from benchmarks.report import absolute_metric

    # What the runs measured at their end; --absolute re-evaluates those that predate it.
    measured = absolute_metric.recorded_all(finished)
    if absolute:
        measured = absolute_metric.measure_all(finished, out_dir)

    results = results_frame(finished, last_evals, measured)
    table4 = table4_frame(results, scenarios, algos, n_uavs, reps)
    markdown = table4_markdown(table4, scenarios, algos, n_uavs, last_evals)
    aggregate = aggregates.aggregate_frame(results, scenarios, algos, focus, reps)
    aggregate_md = aggregates.aggregate_markdown(aggregate, algos, last_evals, reps, focus)
    # Everything is rendered into a staging folder swapped in whole (output_set): a report
    # killed while drawing leaves the previous set, not half of each.
    with output_set.staged(out_dir, OUTPUT_FILES) as staging:
        write_missing(staging, not_finished, len(finished) + len(not_finished))
        atomic_write_bytes(staging / "results.csv", _csv_bytes(results))
        atomic_write_bytes(staging / "table4.csv", _csv_bytes(table4))
        atomic_write_bytes(staging / "table4.md", markdown.encode("utf-8"))
        summary_md = summary_markdown(
            table4, scenarios, algos, n_uavs, last_evals, targets_per_scenario(finished)
        )
        atomic_write_bytes(staging / "summary.md", summary_md.encode("utf-8"))
        atomic_write_bytes(staging / "aggregate.csv", _csv_bytes(aggregate))
        atomic_write_bytes(staging / "aggregate.md", aggregate_md.encode("utf-8"))
        budget_text = f"budget {', '.join(budgets)}"
        for scenario in scenarios:
            curves: dict[tuple[str, int], list[pd.DataFrame]] = {}
            for run in finished:
                if run.key.scenario == scenario:
                    curves.setdefault((run.key.algo, run.key.n_uavs), []).append(run.curve)
            if not curves:
                continue
            title = f"{scenario}, {budget_text}"
            fig9 = plots.render_fig9(curves, algos, n_uavs, title, reps=reps)
            atomic_write_bytes(staging / f"fig9_{scenario}.png", fig9)
            fig10 = plots.render_fig10(curves, n_uavs, title, reps=reps)
            atomic_write_bytes(staging / f"fig10_{scenario}.png", fig10)
            png = compute.render_score_vs_compute(finished, scenario, algos, n_uavs)
            if png is not None:
                atomic_write_bytes(staging / f"score_vs_compute_{scenario}.png", png)
        cost = compute.compute_frame(results)
        atomic_write_bytes(staging / "score_vs_compute.csv", _csv_bytes(cost))
        cost_md = compute.compute_markdown(cost, algos, last_evals)
        atomic_write_bytes(staging / "score_vs_compute.md", cost_md.encode("utf-8"))
        bounds = normalisers(results)
        figures = aggregate_plots.render_all(
            results, finished, bounds, scenarios, algos, budget_text, last_evals, reps
        )
        for name, png in figures.items():
            atomic_write_bytes(staging / name, png)
        document = marl_eval.export(finished, measured)
        atomic_write_bytes(staging / marl_eval.FILE_NAME, marl_eval.dumps(document))
    return Report(out_dir, markdown + "\n" + aggregate_md, results, table4, aggregate, not_finished)
