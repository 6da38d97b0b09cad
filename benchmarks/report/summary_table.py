"""The one-screen summary of a sweep per scenario: summary.md.

`table4.md` has a table per scenario and UAV count with every column; the summary turns
it around, a table per metric with a row per algorithm and a column per UAV count, so
a reader sees how each algorithm fares across team sizes at a glance (the README's lead
tables are this file). Every cell is a run's score (the mean of its last evaluations)
as mean [95% CI] over seeds, read from the `table4_frame`. A learner's targets-found
cell is marked ↑ when its whole CI lies above random's mean in the same cell and ↓ when
its whole CI lies below: the learner issue's "above random, CI excluding random's mean".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import pandas as pd

from algos.registry import LEARNERS
from benchmarks.report.paper_numbers import display_name
from benchmarks.report.table4 import NORMALISED, format_cell

ABSOLUTE_TITLE = (
    "Targets found{of} on fresh episodes (absolute metric: each run's best policy on "
    "its own fresh evaluation episodes; the headline where layouts are drawn)"
)
"""The first table of a scenario where runs measured the absolute metric (SPEC §10):
the last-k score replays one fixed set of evaluation episodes per seed, the absolute
metric fresh ones, ten times as many."""
SUMMARY_METRICS = (
    ("targets_found", "Targets found{of}", 2),
    (NORMALISED, "Normalised score (0 = random, 1 = best reference)", 2),
    ("episode_reward", "Team episode reward", 0),
    ("success_rate", "Success rate (all{n} found)", 2),
)
"""(metric, title, digits) of each summary table, in order; a title's {of} / {n} become
" (of 45)" / " 45" where the scenario's number of targets is known."""


def versus_random(algo: str, targets: pd.Series, random_mean: float | None) -> str:
    """' ↑' / ' ↓' when a learner's targets-found CI (`targets`: its cell's statistics)
    lies above / below random's mean in the same cell. A variant (`podqn@algo.x=y`) is
    its learner's."""
    learner = algo.partition("@")[0]
    if learner not in LEARNERS or random_mean is None or targets["n_seeds"] < 2:  # 1 seed: no CI
        return ""
    if targets["ci_low"] > random_mean:
        return " ↑"
    return " ↓" if targets["ci_high"] < random_mean else ""


def seeds_header(n_uavs: Sequence[int]) -> str:
    """The seed-count column's header; with several UAV counts it names them in column
    order, so "0 / 3" reads as 0 runs at the first count and 3 at the second, not 0 of 3."""
    if len(n_uavs) == 1:
        return "Seeds"
    return f"Seeds ({' / '.join(str(n) for n in n_uavs)} UAVs)"


def summary_markdown(
    table: pd.DataFrame,
    scenarios: Sequence[str],
    algos: Sequence[str],
    n_uavs: Sequence[int],
    last_evals: int,
    n_targets: Mapping[str, int] | None = None,
) -> str:
    """summary.md: per scenario, one table per metric of SUMMARY_METRICS (`n_targets`: each
    scenario's number of targets, for the titles)."""
    full = table.set_index(["scenario", "n_uavs", "evaluation", "metric", "statistic"])
    full = full.sort_index()
    lines = [
        "# Summary per scenario",
        "",
        f"Each run's score is the mean of its last {last_evals} greedy evaluations; cells "
        "are mean [95% stratified-bootstrap CI of the mean] over seeds (rliable). A "
        "learner's targets found is marked ↑ (↓) when its whole CI lies above (below) "
        "random's mean in the same cell. Where runs measured it, the first table is the "
        "absolute metric; a row marked '(k of m runs)' or 'not measured' has runs that "
        "predate it. Full tables: table4.md.",
    ]

    def frame_of(scenario: str, n: int, metric: str) -> pd.DataFrame:
        return full.loc[(scenario, n, "last", metric)]

    def random_mean(scenario: str, n: int, evaluation: str = "last") -> float | None:
        frame = full.loc[(scenario, n, evaluation, "targets_found")]
        if "random" not in frame.columns or not frame.loc["n_seeds", "random"]:
            return None
        return frame.loc["mean", "random"]

    for scenario in scenarios:
        present = [n for n in n_uavs if any(frame_of(scenario, n, "targets_found").loc["n_seeds"])]
        if not present:
            continue
        lines += ["", f"## {scenario}"]
        count = (n_targets or {}).get(scenario)
        tables = [
            ("last", metric, template, digits) for metric, template, digits in SUMMARY_METRICS
        ]
        if any(
            any(full.loc[(scenario, n, "absolute", "targets_found")].loc["n_seeds"])
            for n in present
        ):
            tables.insert(0, ("absolute", "targets_found", ABSOLUTE_TITLE, 2))
        for evaluation, metric, template, digits in tables:
            title = template.format(
                of=f" (of {count})" if count else "", n=f" {count}" if count else ""
            )
            rows = []
            for algo in algos:
                cells = [full.loc[(scenario, n, evaluation, metric)][algo] for n in present]
                runs = [frame_of(scenario, n, "targets_found")[algo]["n_seeds"] for n in present]
                if not any(c["n_seeds"] for c in cells):
                    if evaluation == "absolute" and any(runs):
                        seeds = " / ".join(str(int(r)) for r in runs)
                        rows.append(  # said, never silently left out (SPEC §10)
                            f"| {display_name(algo)} | "
                            + " | ".join("not measured" for _ in present)
                            + f" | 0 of {seeds} |"
                        )
                    continue  # no runs, or a metric undefined here (no random / reference)
                texts = [format_cell(c, digits, with_std=False) for c in cells]
                if evaluation == "absolute":  # some runs predate the metric: say how many
                    texts = [
                        t if c["n_seeds"] == r else f"{t} ({int(c['n_seeds'])} of {int(r)} runs)"
                        for t, c, r in zip(texts, cells, runs, strict=True)
                    ]
                if metric == "targets_found":
                    randoms = [random_mean(scenario, n, evaluation) for n in present]
                    marks = [versus_random(algo, c, r) for c, r in zip(cells, randoms, strict=True)]
                    texts = [t + m for t, m in zip(texts, marks, strict=True)]
                seeds = " / ".join(str(c["n_seeds"]) for c in cells)
                rows.append(f"| {display_name(algo)} | " + " | ".join(texts) + f" | {seeds} |")
            if rows:
                columns = " | ".join(f"{n} UAVs" for n in present)
                lines += [
                    "",
                    f"**{title}**",
                    "",
                    f"| Algorithm | {columns} | {seeds_header(present)} |",
                ]
                lines += ["|---|" + "---|" * (len(present) + 1), *rows]
    return "\n".join(lines) + "\n"
