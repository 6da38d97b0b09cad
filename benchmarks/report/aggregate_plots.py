"""rliable's figures of the normalised score: performance profiles, sample efficiency.

- `performance_profile.png`: one panel per scenario (its UAV counts pooled) and one for
  all scenarios: for each threshold tau, the fraction of runs whose normalised score
  exceeds tau (rliable's score distribution), with its 95% stratified-bootstrap band.
  A curve further up and right is better; where two cross, neither dominates.
- `sample_efficiency.png`: one panel per scenario: the IQM over runs and UAV counts of
  the normalised score at each evaluation, against environment frames, with its 95%
  stratified-bootstrap band (each run's curve normalised with its cell's random and best
  reference scores; seeds aligned as in Figure 9).

Styles are `benchmarks.report.plots`' (reference policies dashed); 0 (random) and 1 (the best
reference) are drawn as thin grey dashed lines.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from benchmarks.report import statistics
from benchmarks.report.aggregate import ALL, scope_tasks, scopes_of, task_scores
from benchmarks.report.paper_numbers import display_name
from benchmarks.report.plots import (
    BAND_ALPHA,
    OKABE_ITO,
    algo_style,
    caption,
    figure_legend,
    png_bytes,
    shared_frames,
    style_axes,
    suptitle,
)
from benchmarks.report.sweep_runs import FinishedRun

PANEL_SIZE_IN = (5.6, 4.4)
PROFILE_POINTS = 101
YLABEL = "IQM normalised score"
UNITS = "normalised score: 0 = random, 1 = best reference policy (targets found)"


def _grid(n_panels: int) -> tuple[Figure, list[Axes]]:
    """A figure with up to three panels a row; unused panels hidden."""
    columns = min(n_panels, 3)
    rows = -(-n_panels // columns)
    figure = Figure(
        figsize=(PANEL_SIZE_IN[0] * columns, PANEL_SIZE_IN[1] * rows + 1.2), layout="constrained"
    )
    axes = list(figure.subplots(rows, columns, squeeze=False).ravel())
    for spare in axes[n_panels:]:
        spare.set_visible(False)
    return figure, axes[:n_panels]


def _band(axes: Axes, x: np.ndarray, mid: np.ndarray, ci: np.ndarray, algo: str, i: int) -> None:
    """One line and its shaded CI, in the algorithm's style."""
    style = algo_style(algo, i)
    axes.plot(
        x,
        mid,
        color=style.colour,
        linestyle=style.dashes,
        linewidth=style.width,
        zorder=style.zorder,
        label=display_name(algo),
        marker="o" if x.size == 1 else None,
    )
    axes.fill_between(
        x, ci[0], ci[1], color=style.colour, alpha=BAND_ALPHA, linewidth=0, zorder=style.zorder - 1
    )


def _markers(axes: Axes, vertical: bool) -> None:
    """Thin dashed lines at 0 (random) and 1 (best reference)."""
    line = axes.axvline if vertical else axes.axhline
    for value in (0.0, 1.0):
        line(value, color=OKABE_ITO["grey"], linestyle="--", linewidth=0.8, zorder=1)


def _finish(figure: Figure, axes: list[Axes], title: str, caption_text: str) -> bytes:
    """Legend of every drawn label, bold title, caption below; PNG bytes."""
    handles: dict[str, Artist] = {}
    for panel in axes:
        for handle, label in zip(*panel.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, handle)
    if handles:
        figure_legend(figure, list(handles.values()), title, fontsize=10, max_columns=6)
    else:
        suptitle(figure, title)
    caption(figure, caption_text)
    return png_bytes(figure)


def _scope_title(scope: str, tasks: Sequence[tuple[str, int]]) -> str:
    counts = ", ".join(str(n) for n in sorted({n for _, n in tasks}))
    where = "all scenarios" if scope == ALL else scope
    return f"{where}: {counts} UAVs"


def render_performance_profile(
    results: pd.DataFrame,
    scenarios: Sequence[str],
    algos: Sequence[str],
    context: str,
    reps: int = statistics.DEFAULT_REPS,
) -> bytes | None:
    """performance_profile.png, or None when no normalised score is defined."""
    scores = task_scores(results)
    if not scores:
        return None
    values = np.concatenate([v for by_task in scores.values() for v in by_task.values()])
    low, high = min(0.0, float(values.min())), max(1.0, float(values.max()))
    taus = np.linspace(low - 0.05 * (high - low), high + 0.05 * (high - low), PROFILE_POINTS)
    scopes = [
        s for s in scopes_of(scenarios) if any(scope_tasks(list(t), s) for t in scores.values())
    ]
    figure, axes = _grid(len(scopes))
    for panel, scope in zip(axes, scopes, strict=True):
        matrices, tasks = {}, set()
        for algo in algos:
            chosen = scope_tasks(list(scores.get(algo, {})), scope)
            if chosen:
                matrices[algo], _ = statistics.stack_runs([scores[algo][t] for t in chosen])
                tasks.update(chosen)
        profiles, cis = statistics.performance_profiles(matrices, taus, reps)
        for i, algo in enumerate(algos):
            if algo in profiles:
                _band(panel, taus, profiles[algo], cis[algo], algo, i)
        _markers(panel, vertical=True)
        style_axes(
            panel, _scope_title(scope, sorted(tasks)), "Fraction of runs with score > τ", None
        )
        panel.xaxis.set_major_formatter("{x:g}")
        panel.set_xlabel("Normalised score τ (0 = random, 1 = best reference)")
        panel.set_ylim(-0.02, 1.02)
    caption = (
        "Lines: fraction of runs (all seeds and UAV counts of the panel) whose normalised "
        f"score exceeds τ. Shaded: 95% stratified-bootstrap CI (rliable, {reps} resamples)."
    )
    return _finish(figure, axes, f"Performance profiles: {context}", caption)


def normalised_curve(
    curve: pd.DataFrame, bounds: tuple[float, float], frames: np.ndarray
) -> np.ndarray:
    """A run's targets found at `frames` (interpolated), normalised with its cell's bounds."""
    low, high = bounds
    targets = np.interp(
        frames, curve["frames"].to_numpy(float), curve["targets_found"].to_numpy(float)
    )
    return (targets - low) / (high - low)


def render_sample_efficiency(
    finished: Sequence[FinishedRun],
    bounds: Mapping[tuple[str, int], tuple[float, float]],
    scenarios: Sequence[str],
    algos: Sequence[str],
    context: str,
    reps: int = statistics.DEFAULT_REPS,
) -> bytes | None:
    """sample_efficiency.png, or None when no scenario has a defined normaliser."""
    usable = [
        r
        for r in finished
        if (r.key.scenario, r.key.n_uavs) in bounds
        and np.subtract(*bounds[(r.key.scenario, r.key.n_uavs)][::-1]) > 0
    ]
    panels = [s for s in scenarios if any(r.key.scenario == s for r in usable)]
    if not panels:
        return None
    figure, axes = _grid(len(panels))
    for panel, scenario in zip(axes, panels, strict=True):
        in_scenario = [r for r in usable if r.key.scenario == scenario]
        frames = shared_frames([r.curve for r in in_scenario])
        tasks = sorted({(r.key.scenario, r.key.n_uavs) for r in in_scenario})
        arrays = {}
        for algo in algos:
            per_task = []
            for task in tasks:
                cell = (task[0], algo, task[1])
                runs = sorted(
                    (r for r in in_scenario if r.key.cell == cell), key=lambda r: r.key.seed
                )
                if runs:
                    per_task.append([normalised_curve(r.curve, bounds[task], frames) for r in runs])
            if per_task and frames.size:
                arrays[algo], _ = statistics.stack_runs(per_task)
        points, cis = statistics.iqm_curves(arrays, reps)
        for i, algo in enumerate(algos):
            if algo in points:
                _band(panel, frames, points[algo], cis[algo], algo, i)
        _markers(panel, vertical=False)
        style_axes(
            panel, _scope_title(scenario, tasks), f"{YLABEL} (0 = random, 1 = best ref.)", None
        )
    caption = (
        "Lines: IQM over runs (seeds x UAV counts) of each evaluation's normalised score "
        f"(targets found). Shaded: 95% stratified-bootstrap CI (rliable, {reps} resamples)."
    )
    return _finish(figure, axes, f"Sample efficiency: {context}", caption)


def render_all(
    results: pd.DataFrame,
    finished: Sequence[FinishedRun],
    bounds: Mapping[tuple[str, int], tuple[float, float]],
    scenarios: Sequence[str],
    algos: Sequence[str],
    context: str,
    last_evals: int,
    reps: int = statistics.DEFAULT_REPS,
) -> dict[str, bytes]:
    """{file name: PNG} of the figures that have something to show."""
    profile_context = f"{context}, run score = mean of the last {last_evals} evaluations"
    figures = {
        "performance_profile.png": render_performance_profile(
            results, scenarios, algos, profile_context, reps
        ),
        "sample_efficiency.png": render_sample_efficiency(
            finished, bounds, scenarios, algos, context, reps
        ),
    }
    return {name: png for name, png in figures.items() if png is not None}
