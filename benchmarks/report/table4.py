"""The paper's Table 4 layout per scenario: table4.csv and table4.md.

`table4.csv` has a row per (scenario, n_uavs, evaluation, metric, statistic) and a column
per algorithm label. `evaluation` says which number of each run the statistics are over:
`last` (the run's score: the mean of its last K evaluations), `final` (its single final
evaluation, what the paper reports), `best` (its best evaluation: optimistic, selected on
the evaluation episodes) or `absolute` (see `benchmarks.report.absolute_metric`; empty unless
the report was asked for it). Statistics over seeds come from `benchmarks.report.statistics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pandas as pd

from algos.registry import CEILINGS, base_name
from algos.training.run_folder import METRICS
from benchmarks.report import statistics
from benchmarks.report.paper_numbers import (
    COMPARABILITY_NOTE,
    PAPER_SCENARIO,
    display_name,
    paper_value,
)

NORMALISED = "normalised_score"
TABLE_METRICS = (NORMALISED, *METRICS)
EVALUATIONS = ("last", "final", "best", "absolute")
STATISTICS = (*statistics.CELL_STATISTICS, "paper")


def table4_frame(
    results: pd.DataFrame,
    scenarios: Sequence[str],
    algos: Sequence[str],
    n_uavs: Sequence[int],
    reps: int = statistics.DEFAULT_REPS,
) -> pd.DataFrame:
    """Table 4 layout: a row per (scenario, n_uavs, evaluation, metric, statistic)."""
    columns = [(e, m) for e in EVALUATIONS for m in TABLE_METRICS]
    cells: dict[tuple[str, int, str], list[dict[str, Any]]] = {}
    for scenario in scenarios:
        for n in n_uavs:
            for algo in algos:
                chosen = results[
                    (results["scenario"] == scenario)
                    & (results["algo"] == algo)
                    & (results["n_uavs"] == n)
                ].sort_values("seed")
                values = chosen[[f"{e}_{m}" for e, m in columns]].to_numpy(dtype=float)
                cells[(scenario, n, algo)] = statistics.cell_statistics(values, reps)
    rows = []
    for scenario in scenarios:
        for n in n_uavs:
            for index, (evaluation, metric) in enumerate(columns):
                for statistic in STATISTICS:
                    row = {"scenario": scenario, "n_uavs": n, "evaluation": evaluation}
                    row |= {"metric": metric, "statistic": statistic}
                    for algo in algos:
                        if statistic == "paper":
                            # The paper reports one final evaluation per cell.
                            show = scenario == PAPER_SCENARIO and evaluation == "final"
                            row[algo] = paper_value(metric, n, algo) if show else None
                        else:
                            row[algo] = cells[(scenario, n, algo)][index][statistic]
                    rows.append(row)
    header = ["scenario", "n_uavs", "evaluation", "metric", "statistic", *algos]
    table = pd.DataFrame(rows, columns=header, dtype=object)
    return table.where(table.notna(), None)  # None (not NaN) marks an undefined statistic


def format_cell(stats_of: pd.Series, digits: int, with_std: bool = True) -> str:
    """'mean ± std [ci_low, ci_high]' of one cell ('mean [ci_low, ci_high]' without std),
    or an em dash if it has no runs."""
    if not stats_of["n_seeds"]:
        return "—"
    mean, std, low, high = (stats_of[k] for k in ("mean", "std", "ci_low", "ci_high"))
    std_text = "n/a" if std is None else f"{std:.{digits}f}"
    spread = f" ± {std_text}" if with_std else ""
    return f"{mean:.{digits}f}{spread} [{low:.{digits}f}, {high:.{digits}f}]"


def _mean_text(stats_of: pd.Series, digits: int) -> str:
    """The mean alone, or an em dash."""
    return "—" if not stats_of["n_seeds"] else f"{stats_of['mean']:.{digits}f}"


def _paper_text(metric: str, n: int, algo: str) -> str:
    """The paper's value as printed, or an em dash where it has none."""
    value = paper_value(metric, n, algo)
    return "—" if value is None else f"{value:g}"


def table4_markdown(
    table: pd.DataFrame,
    scenarios: Sequence[str],
    algos: Sequence[str],
    n_uavs: Sequence[int],
    last_evals: int,
) -> str:
    """Table 4 as Markdown: one table per scenario and UAV count (the paper beside `paper`)."""
    lines = [
        "## Greedy evaluation per scenario (layout of the paper's Table 4)",
        "",
        f"A run's score is the mean of its last {last_evals} evaluations; cells show mean ± "
        "std [95% stratified-bootstrap CI of the mean (rliable)] over seeds. With one seed, "
        "std is n/a and the CI is the value. *Final*: each run's single final evaluation "
        "(what the paper reports, so the paper's numbers stand beside it); *best*: each "
        "run's best evaluation (optimistic: chosen on the evaluation episodes). Normalised "
        "score: (targets - random) / (best reference - random) in the same scenario and UAV "
        "count (the Oracle, which reads the true targets, is the ceiling, not a reference). "
        "Best mean targets found per table in bold, the Oracle aside.",
    ]
    indexed = table.set_index(["scenario", "n_uavs", "evaluation", "metric", "statistic"])
    indexed = indexed.sort_index()
    has_absolute = any(
        indexed.loc[(s, n, "absolute", "targets_found", "n_seeds"), list(algos)].any()
        for s in scenarios
        for n in n_uavs
    )
    for scenario in scenarios:
        paper = scenario == PAPER_SCENARIO
        for n in n_uavs:
            if not any(indexed.loc[(scenario, n, "last", "targets_found", "n_seeds"), list(algos)]):
                continue  # nothing ran for this UAV count in this scenario
            header = ["Algorithm", "Normalised score", "Targets found", "Targets (final)"]
            header += ["Paper"] if paper else []
            header += ["Targets (best)"] + (["Targets (absolute)"] if has_absolute else [])
            header += ["Episode reward"] + (["Paper (final)"] if paper else [])
            header += ["Success rate", "Seeds"]
            lines += ["", f"### {scenario}: {n} UAVs", ""]
            if paper:
                lines += [COMPARABILITY_NOTE, ""]
            lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]

            def cell(evaluation: str, metric: str, algo: str, where=(scenario, n)) -> pd.Series:
                return indexed.loc[(*where, evaluation, metric), algo]

            contenders = [a for a in algos if base_name(a) not in CEILINGS]  # not the oracle
            means = indexed.loc[(scenario, n, "last", "targets_found", "mean"), contenders]
            means = means.dropna()
            best = means.astype(float).idxmax() if len(means) else None
            for algo in algos:
                if not cell("last", "targets_found", algo)["n_seeds"] and not (
                    paper and paper_value("targets_found", n, algo) is not None
                ):
                    continue  # neither our runs nor the paper's number to show
                targets = format_cell(cell("last", "targets_found", algo), 2)
                columns = [display_name(algo), format_cell(cell("last", NORMALISED, algo), 2)]
                columns.append(f"**{targets}**" if algo == best else targets)
                columns.append(format_cell(cell("final", "targets_found", algo), 2))
                if paper:
                    columns.append(_paper_text("targets_found", n, algo))
                columns.append(_mean_text(cell("best", "targets_found", algo), 2))
                if has_absolute:
                    columns.append(format_cell(cell("absolute", "targets_found", algo), 2))
                columns.append(format_cell(cell("last", "episode_reward", algo), 1))
                if paper:
                    columns.append(_paper_text("episode_reward", n, algo))
                columns.append(format_cell(cell("last", "success_rate", algo), 2))
                columns.append(str(cell("last", "targets_found", algo)["n_seeds"]))
                lines.append("| " + " | ".join(columns) + " |")
    return "\n".join(lines) + "\n"
