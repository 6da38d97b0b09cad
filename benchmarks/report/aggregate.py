"""Aggregates over cells of the normalised score: aggregate.csv and aggregate.md.

A task is one (scenario, UAV count); a run's value is its normalised score (SPEC §6) of
the cell score (mean of its last K evaluations). For every algorithm label and every
scope (each scenario, its UAV counts as tasks; and `all`, every scenario and UAV count),
rliable's mean, median, IQM and optimality gap with stratified-bootstrap 95% CIs; and
the probability that the focus algorithm (PODQN) improves on each other label, on the
tasks both ran, also per task (scope `<scenario>/n<count>`) where a scenario has several;
and, with a ceiling row (the oracle), the share of the gap from the best reference to
the ceiling that each label closes (`gap_closed`). Tasks whose normaliser is undefined
(no `random` or no reference run in that scenario and UAV count) are left out, as are
runs beyond the smallest run count of an algorithm's tasks (rliable needs `runs x
tasks`): `runs_left_out` counts them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from algos.registry import CEILINGS
from benchmarks.report import statistics
from benchmarks.report.paper_numbers import display_name

ALL = "all"
COLUMNS = (
    "scope",
    "algo",
    "statistic",
    "versus",
    "value",
    "ci_low",
    "ci_high",
    "n_tasks",
    "n_runs",
    "runs_left_out",
)
Task = tuple[str, int]


def task_scores(
    results: pd.DataFrame, column: str = "last_normalised_score"
) -> dict[str, dict[Task, np.ndarray]]:
    """algo -> (scenario, n_uavs) -> its runs' values of `column`, in seed order."""
    defined = results.dropna(subset=[column]).sort_values("seed")
    out: dict[str, dict[Task, np.ndarray]] = {}
    for (algo, scenario, n), runs in defined.groupby(["algo", "scenario", "n_uavs"], sort=True):
        out.setdefault(algo, {})[(scenario, int(n))] = runs[column].to_numpy(dtype=float)
    return out


def scope_tasks(tasks: Sequence[Task], scope: str) -> list[Task]:
    """The tasks of a scope: one scenario's UAV counts, one task (`task_scope`), or every
    task for `all`."""
    return sorted(t for t in tasks if scope in (ALL, t[0], task_scope(t)))


def task_scope(task: Task) -> str:
    """The scope of one task: `unknown/n4`."""
    return f"{task[0]}/n{task[1]}"


def scopes_of(scenarios: Sequence[str]) -> list[str]:
    """Each scenario, then `all` when there is more than one."""
    return [*scenarios, ALL] if len(scenarios) > 1 else list(scenarios)


def task_scopes(scores: dict[str, dict[Task, np.ndarray]], scenarios: Sequence[str]) -> list[str]:
    """Each task's own scope, for the scenarios with several tasks (one task's scope would
    repeat its scenario's)."""
    tasks = sorted({t for by_task in scores.values() for t in by_task if t[0] in scenarios})
    return [task_scope(t) for t in tasks if sum(other[0] == t[0] for other in tasks) > 1]


def _aggregate_rows(scores, scope: str, algos: Sequence[str], reps: int) -> list[tuple]:
    """The four aggregates of each label over the scope's tasks."""
    matrices: dict[str, np.ndarray] = {}
    counts: dict[str, tuple[int, int, int]] = {}
    for algo in algos:
        tasks = scope_tasks(list(scores.get(algo, {})), scope)
        if tasks:
            matrix, left_out = statistics.stack_runs([scores[algo][t] for t in tasks])
            matrices[algo] = matrix
            counts[algo] = (len(tasks), matrix.size, left_out)
    return [
        (scope, algo, name, None, value, low, high, *counts[algo])
        for algo, estimates in statistics.aggregate_intervals(matrices, reps).items()
        for name, (value, low, high) in estimates.items()
    ]


def _improvement_rows(scores, scope: str, algos: Sequence[str], focus: str, reps: int):
    """P(focus > other) over the tasks of the scope both ran."""
    if focus not in scores:
        return []
    rows = []
    for other in algos:
        if other == focus or other not in scores:
            continue
        shared = sorted(set(scope_tasks(list(scores[focus]), scope)) & set(scores[other]))
        if not shared:
            continue
        x, left_x = statistics.stack_runs([scores[focus][t] for t in shared])
        y, left_y = statistics.stack_runs([scores[other][t] for t in shared])
        value, low, high = statistics.probability_of_improvement(x, y, reps)
        runs = (len(shared), x.size + y.size, left_x + left_y)
        rows.append((scope, focus, "probability_of_improvement", other, value, low, high, *runs))
    return rows


def _gap_rows(scores, scope: str, algos: Sequence[str], reps: int) -> list[tuple]:
    """The share of the gap from the best reference (normalised score 1) to a ceiling's
    mean that each label's runs close, `(score - 1) / (ceiling - 1)` per run, averaged
    over runs and tasks with a stratified-bootstrap CI. Like the normalised score it holds
    its two ends fixed at their means (the uncertainty of a lead over the reference is
    P(improvement)'s); tasks where the ceiling is not above the best reference are left
    out (no gap to close)."""
    rows = []
    for ceiling in (c for c in CEILINGS if c in scores):
        heights = {t: float(np.mean(v)) - 1.0 for t, v in scores[ceiling].items()}
        for algo in algos:
            if algo == ceiling or algo not in scores:
                continue
            tasks = [t for t in scope_tasks(list(scores[algo]), scope) if heights.get(t, 0) > 0]
            if not tasks:
                continue
            shares = [(scores[algo][t] - 1.0) / heights[t] for t in tasks]
            matrix, left_out = statistics.stack_runs(shares)
            points, intervals = statistics.interval_estimates({"gap": matrix}, _task_mean, reps)
            low, high = intervals["gap"].ravel()
            rows.append(
                (scope, algo, "gap_closed", ceiling, float(points["gap"]), float(low),
                 float(high), len(tasks), matrix.size, left_out)
            )  # fmt: skip
    return rows


def _task_mean(scores: np.ndarray) -> float:
    """The mean over tasks of each task's mean over runs."""
    return float(np.mean(statistics.column_means(scores)))


def aggregate_frame(
    results: pd.DataFrame,
    scenarios: Sequence[str],
    algos: Sequence[str],
    focus: str = "podqn",
    reps: int = statistics.DEFAULT_REPS,
) -> pd.DataFrame:
    """One row per (scope, algo, statistic[, versus]): value and 95% CI; `COLUMNS`."""
    scores = task_scores(results)
    scopes, rows = scopes_of(scenarios), []
    for scope in scopes:
        rows += _aggregate_rows(scores, scope, algos, reps)
    for scope in [*scopes, *task_scopes(scores, scenarios)]:
        rows += _improvement_rows(scores, scope, algos, focus, reps)
        rows += _gap_rows(scores, scope, algos, reps)
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _interval(row: pd.Series) -> str:
    def number(value: float) -> str:
        return f"{value:.2f}".replace("-0.00", "0.00")  # no sign on what rounds to zero

    return f"{number(row['value'])} [{number(row['ci_low'])}, {number(row['ci_high'])}]"


def aggregate_markdown(
    aggregate: pd.DataFrame, algos: Sequence[str], last_evals: int, reps: int, focus: str
) -> str:
    """aggregate.md: per scope, a table of the four aggregates; then the probabilities."""
    lines = [
        "## Aggregates over scenarios and UAV counts (rliable)",
        "",
        f"Normalised score of each run's score (mean of its last {last_evals} evaluations): "
        "(targets - random) / (best reference - random) in its scenario and UAV count, so "
        "0 is random and 1 the best reference policy. A task is one scenario and UAV count. "
        "IQM: mean of the middle 50% of all runs and tasks (robust to outlier runs). "
        "Optimality gap: mean shortfall below 1 (lower is better). Brackets: 95% "
        f"stratified-bootstrap CIs ({reps} resamples; runs resampled within tasks). "
        "Reference policies are marked (ref.) and dashed in the figures; the Oracle (it "
        "reads the episode's true targets) is the dotted ceiling, never the best reference, "
        "so its score may exceed 1.",
    ]
    aggregates = aggregate[aggregate["versus"].isna()]
    for scope, in_scope in aggregates.groupby("scope", sort=False):
        tasks = int(in_scope["n_tasks"].max())
        title = "all scenarios" if scope == ALL else f"scenario {scope}"
        lines += ["", f"### {title} ({tasks} task{'s' * (tasks != 1)} at most)", ""]
        lines += ["| Algorithm | IQM | Mean | Median | Optimality gap | Tasks | Runs | Left out |"]
        lines += ["|---|---|---|---|---|---|---|---|"]
        by_algo = in_scope.set_index(["algo", "statistic"])
        for algo in algos:
            if algo not in by_algo.index.get_level_values(0):
                continue
            row = by_algo.loc[algo]
            name = display_name(algo)  # reference policies' names say "(ref.)"
            cells = [_interval(row.loc[s]) for s in ("iqm", "mean", "median", "optimality_gap")]
            counts = [str(int(row.iloc[0][k])) for k in ("n_tasks", "n_runs", "runs_left_out")]
            lines.append("| " + " | ".join([name, *cells, *counts]) + " |")
    improvement = aggregate[aggregate["statistic"] == "probability_of_improvement"]
    lines += ["", f"### Probability of improvement of {display_name(focus)}", ""]
    if improvement.empty:
        lines.append(f"No {display_name(focus)} runs with a defined normalised score.")
    else:
        lines += [
            f"P({display_name(focus)} > X): the chance that a run of {display_name(focus)} "
            "scores higher than a run of X on a task, averaged over the tasks both ran "
            "(0.5: no difference; a CI above 0.5: a statistically meaningful improvement).",
            "",
            "| Scope | X | P(improvement) | Tasks |",
            "|---|---|---|---|",
        ]
        for _, row in improvement.iterrows():
            lines.append(
                f"| {row['scope']} | {display_name(row['versus'])} | {_interval(row)} | "
                f"{int(row['n_tasks'])} |"
            )
    lines += _gap_markdown(aggregate[aggregate["statistic"] == "gap_closed"], algos)
    return "\n".join(lines) + "\n"


def _gap_markdown(gaps: pd.DataFrame, algos: Sequence[str]) -> list[str]:
    """Per ceiling, a table of each label's `gap_closed` in every scope."""
    lines: list[str] = []
    scopes = list(dict.fromkeys(gaps["scope"]))
    for ceiling, rows in gaps.groupby("versus", sort=False):
        name = display_name(ceiling)
        lines += [
            "",
            f"### Share of the gap from the best reference to the {name} closed",
            "",
            f"(score - best reference) / ({name} - best reference), each run's normalised "
            f"score against the two means: 0 is the best reference, 1 the {name}, below 0 "
            "below the best reference. The ends are held at their means, as the normalised "
            "score holds its own; P(improvement) above carries the reference's spread.",
            "",
            "| Algorithm | " + " | ".join(scopes) + " |",
            "|---|" + "---|" * len(scopes),
        ]
        by_key = rows.set_index(["algo", "scope"])
        for algo in algos:
            if algo in set(rows["algo"]):
                cells = [
                    _interval(by_key.loc[(algo, scope)]) if (algo, scope) in by_key.index else "-"
                    for scope in scopes
                ]
                lines.append("| " + " | ".join([display_name(algo), *cells]) + " |")
    return lines
