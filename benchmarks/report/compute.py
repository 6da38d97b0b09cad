"""Score against compute (SPEC §10): what a core-second buys each learner.

Every evaluation row of eval.csv records `wall_time_s`, the seed's collection and update
time so far (evaluation excluded; for seeds trained side by side, its collection plus
its share of the stacked updates): wall clock of a one-thread job, so core-seconds
where the job had its core to itself and more where jobs shared cores (a grid run with
more jobs than cores, or beside other work, reads slower than it is). The figure draws each learner's
mean targets found over seeds at each evaluation against the median of those seconds
(log scale), one panel per UAV count; non-learners cost no training, so they are
horizontal lines at their score. The table gives, per learner and UAV count, the
seconds a seed used in all, its last-k score and, where measured, its absolute metric.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from algos.registry import get_algorithm
from benchmarks.report.paper_numbers import display_name
from benchmarks.report.sweep_runs import FinishedRun

TABLE_COLUMNS = (
    "scenario", "n_uavs", "algo", "seeds", "budget", "frames", "cpu_s_per_seed",
    "last_score", "absolute_targets_found",
)  # fmt: skip


def _learns(algo: str) -> bool:
    return get_algorithm(algo.split("@", 1)[0]).learns


def compute_frame(results: pd.DataFrame) -> pd.DataFrame:
    """One row per (scenario, n_uavs, algo) cell of `results` (build.results_frame):
    seeds, frames, the median core-seconds per seed and the mean scores."""
    rows = []
    for (scenario, n_uavs, algo), cell in results.groupby(["scenario", "n_uavs", "algo"]):
        rows.append(
            {
                "scenario": scenario,
                "n_uavs": int(n_uavs),
                "algo": algo,
                "seeds": len(cell),
                "budget": ",".join(sorted(set(cell["budget"]))),
                "frames": int(cell["frames"].median()),
                "cpu_s_per_seed": round(float(cell["wall_time_s"].median()), 1),
                "last_score": round(float(cell["last_targets_found"].mean()), 2),
                "absolute_targets_found": round(float(cell["absolute_targets_found"].mean()), 2),
            }
        )
    return pd.DataFrame(rows, columns=list(TABLE_COLUMNS))


def compute_markdown(frame: pd.DataFrame, algos: Sequence[str], last_evals: int) -> str:
    """score_vs_compute.md: per scenario and UAV count, the learners by core-seconds."""
    lines = [
        "# Score against compute",
        "",
        "Core-s per seed: the median over seeds of a seed's collection and update time "
        "(wall clock of a one-thread job, evaluation excluded; seeds trained side by side "
        "count their share of the stacked updates; inflated where jobs shared cores). Score: mean over seeds of the last {last_evals} "
        "evaluations; absolute: the best policy on fresh episodes, where measured.",
    ]
    order = {algo: index for index, algo in enumerate(algos)}
    for (scenario, n_uavs), cell in frame.groupby(["scenario", "n_uavs"], sort=False):
        learners = cell[[_learns(a) for a in cell["algo"]]]
        if learners.empty:
            continue
        lines += ["", f"## {scenario}, {n_uavs} UAVs", ""]
        lines += ["| Algorithm | Budget | Frames | Core-s per seed | Score | Absolute | Seeds |"]
        lines += ["|---|---|---|---|---|---|---|"]
        for _, row in learners.sort_values("algo", key=lambda s: s.map(order)).iterrows():
            absolute = row["absolute_targets_found"]
            lines.append(
                f"| {display_name(row['algo'])} | {row['budget']} | {row['frames']:,} | "
                f"{row['cpu_s_per_seed']:,.0f} | {row['last_score']:.2f} | "
                f"{'-' if np.isnan(absolute) else f'{absolute:.2f}'} | {row['seeds']} |"
            )
    return "\n".join(lines) + "\n"


def render_score_vs_compute(
    finished: Sequence[FinishedRun], scenario: str, algos: Sequence[str], n_uavs: Sequence[int]
) -> bytes | None:
    """score_vs_compute_<scenario>.png, or None without a learner's runs there."""
    from matplotlib.figure import Figure

    from benchmarks.report import plots  # matplotlib once there is something to draw

    runs = [run for run in finished if run.key.scenario == scenario]
    present = [n for n in n_uavs if any(r.key.n_uavs == n and _learns(r.key.algo) for r in runs)]
    if not present:
        return None
    figure = Figure(figsize=(4.2 * len(present), 4.2), layout="constrained")
    axes_row = figure.subplots(1, len(present), squeeze=False)[0]
    for axes, n in zip(axes_row, present, strict=True):
        for index, algo in enumerate(algos):
            curves = [r.curve for r in runs if r.key.algo == algo and r.key.n_uavs == n]
            if not curves:
                continue
            style = plots.algo_style(algo, index)
            length = min(len(c) for c in curves)
            found = np.mean([c["targets_found"].to_numpy()[:length] for c in curves], axis=0)
            label = display_name(algo)
            if not _learns(algo):
                axes.axhline(found.mean(), color=style.colour, linestyle="--", lw=1, label=label)
                continue
            seconds = np.median([c["wall_time_s"].to_numpy()[:length] for c in curves], axis=0)
            keep = seconds > 0  # frame 0 costs nothing: no point on a log axis
            axes.plot(seconds[keep], found[keep], color=style.colour, lw=style.width,
                      label=label)  # fmt: skip
        axes.set_xscale("log")
        axes.set_title(f"{n} UAVs")
        axes.set_xlabel("core-seconds per seed (one-thread job)")
        axes.grid(alpha=0.3)
    axes_row[0].set_ylabel("targets found (mean over seeds)")
    handles = {}  # one entry per label, whichever panel drew it
    for axes in axes_row:
        handles |= dict(zip(*reversed(axes.get_legend_handles_labels()), strict=True))
    title = f"{scenario}: score against compute (non-learners dashed)"
    plots.figure_legend(figure, list(handles.values()), title, fontsize=8, max_columns=6)
    return plots.png_bytes(figure)
