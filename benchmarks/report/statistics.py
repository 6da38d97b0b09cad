"""Every statistic over seeds, computed with rliable (Agarwal et al., NeurIPS 2021).

rliable's conventions, as the MARL community reports them (Gorsane et al., 2022):
scores are arranged `runs x tasks` (a task here is a scenario and UAV count); interval
estimates are percentile stratified-bootstrap 95% CIs (runs resampled within each task,
tasks kept); the aggregates are the mean, the median of task means, the interquartile
mean (IQM: the mean of the middle 50% of all runs and tasks) and the optimality gap
(how far below 1 the normalised scores fall on average, clipped at 1).

Reproducibility: rliable 1.2.0's bootstraps draw their indices from numpy's *global*
RNG (`np.random.choice` in `StratifiedBootstrap.update_indices`; the `random_state`
they accept only seeds arch's own generator, which they never use). Every call here
therefore seeds the global RNG with `SEED` first and restores its state afterwards, so a
report is the same bit for bit and leaves no trace on other users of `np.random`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from types import ModuleType

import numpy as np

CONFIDENCE = 0.95
DEFAULT_REPS = 2_000  # rliable's default for profiles; `--reps` raises it for a paper
SEED = 74
AGGREGATES = ("mean", "median", "iqm", "optimality_gap")
CELL_STATISTICS = ("mean", "std", "ci_low", "ci_high", "iqm", "n_seeds")


@functools.cache
def rliable() -> tuple[ModuleType, ModuleType]:
    """(rliable.library, rliable.metrics), imported once.

    rliable pins `arch<8`, and arch 7.2 decorates a method at import with pandas' private
    `deprecate_kwarg(old, new)`, which pandas 3 changed to `deprecate_kwarg(klass, old,
    new)`. The shim supplies the warning class for that call during the import only.
    """
    import pandas.util._decorators as decorators

    original = decorators.deprecate_kwarg

    def pandas2_signature(*args, **kwargs):
        if args and isinstance(args[0], str):
            args = (FutureWarning, *args)
        return original(*args, **kwargs)

    decorators.deprecate_kwarg = pandas2_signature
    try:
        from rliable import library, metrics
    finally:
        decorators.deprecate_kwarg = original
    return library, metrics


@contextmanager
def seeded(seed: int = SEED) -> Iterator[None]:
    """numpy's global RNG seeded for rliable, and restored on the way out."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def interval_estimates(
    scores: Mapping[str, np.ndarray | Sequence[np.ndarray]],
    func: Callable[..., np.ndarray],
    reps: int = DEFAULT_REPS,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """rliable's `get_interval_estimates`, each key seeded alike (so a key's CI does not
    depend on which other keys were asked for): (point estimates, 2 x ... CIs)."""
    library, _ = rliable()
    points, intervals = {}, {}
    for key, value in scores.items():
        with seeded():
            point, interval = library.get_interval_estimates(
                {key: value}, func, reps=reps, confidence_interval_size=CONFIDENCE
            )
        points[key], intervals[key] = np.asarray(point[key]), np.asarray(interval[key])
    return points, intervals


def column_means(scores: np.ndarray) -> np.ndarray:
    """The mean of each column (task) over runs: rliable's per-task sample mean."""
    return np.mean(scores, axis=0)


def cell_statistics(values: np.ndarray, reps: int = DEFAULT_REPS) -> list[dict[str, float | int]]:
    """Per column of `values` (seeds x columns, NaN = not measured): mean, std (ddof=1),
    the 95% bootstrap CI of the mean, IQM and seed count; NaN where undefined.

    The fully measured columns share one stratified bootstrap (each column's seeds are
    resampled on their own, so every column gets a plain bootstrap of its mean); a column
    that only some seeds measured is bootstrapped alone on those seeds. One seed, or
    identical seeds, give a zero-width interval at the value.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    _, metrics = rliable()
    out: list[dict[str, float | int]] = []
    finite = np.isfinite(values)
    full = [c for c in range(values.shape[1]) if finite[:, c].all() and len(values) > 1]
    low = np.full(values.shape[1], np.nan)
    high = np.full(values.shape[1], np.nan)
    if full:
        _, ci = interval_estimates({"cell": values[:, full]}, column_means, reps)
        low[full], high[full] = ci["cell"]
    for column in range(values.shape[1]):
        x = values[finite[:, column], column]
        stats: dict[str, float | int] = dict.fromkeys(CELL_STATISTICS, np.nan)
        stats["n_seeds"] = int(x.size)
        if x.size:
            stats["mean"] = float(metrics.aggregate_mean(x[:, None]))
            stats["iqm"] = float(metrics.aggregate_iqm(x[:, None]))
            stats["std"] = float(x.std(ddof=1)) if x.size > 1 else np.nan
            if x.size > 1 and column not in full:
                _, ci = interval_estimates({"cell": x[:, None]}, column_means, reps)
                low[column], high[column] = ci["cell"][:, 0]
            if x.size == 1 or np.ptp(x) == 0:  # exact; pin it so float noise cannot leak in
                low[column] = high[column] = stats["mean"]
            stats["ci_low"], stats["ci_high"] = float(low[column]), float(high[column])
        out.append(stats)
    return out


def trimmed_iqm(scores: np.ndarray) -> np.ndarray:
    """IQM over the first axis of a `values x ...` array: the trimming of rliable's
    `aggregate_iqm` (scipy's `trim_mean`, `int(0.25 * n)` cut from each end), by one
    sort. scipy's call costs ~200-400 us and runs once per bootstrap resample; this costs
    ~10 us (tests check the two agree)."""
    ordered = np.sort(scores, axis=0)
    cut = int(0.25 * ordered.shape[0])
    return ordered[cut : ordered.shape[0] - cut].mean(axis=0)


def aggregates(scores: np.ndarray) -> np.ndarray:
    """rliable's mean, median, IQM and optimality gap of one `runs x tasks` matrix."""
    _, metrics = rliable()
    return np.array(
        [
            metrics.aggregate_mean(scores),
            metrics.aggregate_median(scores),
            trimmed_iqm(scores.ravel()),
            metrics.aggregate_optimality_gap(scores),
        ]
    )


def aggregate_intervals(
    scores: Mapping[str, np.ndarray], reps: int = DEFAULT_REPS
) -> dict[str, dict[str, tuple[float, float, float]]]:
    """Per key: {aggregate: (point, ci_low, ci_high)} over its `runs x tasks` matrix."""
    points, intervals = interval_estimates(scores, aggregates, reps)
    return {
        key: {
            name: (float(points[key][i]), float(intervals[key][0, i]), float(intervals[key][1, i]))
            for i, name in enumerate(AGGREGATES)
        }
        for key in scores
    }


def improvement_probability(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) per task, averaged over tasks: rliable's `probability_of_improvement`
    (the Mann-Whitney U statistic over `n_x * n_y`; ties count one half) by counting
    pairs, which is exact and ~100x faster than its per-task `scipy.stats.mannwhitneyu`
    (it runs once per bootstrap resample; tests check the two agree)."""
    x, y = x[:, None, :], y[None, :, :]
    return float(np.mean(np.mean(x > y, axis=(0, 1)) + 0.5 * np.mean(x == y, axis=(0, 1))))


def probability_of_improvement(
    x: np.ndarray, y: np.ndarray, reps: int = DEFAULT_REPS
) -> tuple[float, float, float]:
    """P(X > Y) averaged over tasks with its 95% CI: (point, low, high).

    `x` and `y` are `runs x tasks` on the same tasks; their run counts may differ (each
    is resampled on its own: rliable's `StratifiedIndependentBootstrap`).
    """
    points, intervals = interval_estimates({"poi": [x, y]}, improvement_probability, reps)
    low, high = intervals["poi"].ravel()
    return float(points["poi"]), float(low), float(high)


def score_distribution(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Fraction of all runs and tasks scoring above each tau: rliable's default profile
    (`run_score_deviation`), vectorised over taus instead of `np.vectorize`."""
    return np.mean(scores.reshape(-1, 1) > np.asarray(taus)[None, :], axis=0)


def performance_profiles(
    scores: Mapping[str, np.ndarray], taus: np.ndarray, reps: int = DEFAULT_REPS
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """rliable's `create_performance_profile` (score distributions) with 95% CIs."""
    library, _ = rliable()
    profiles, intervals = {}, {}
    for key, value in scores.items():
        with seeded():
            profile, interval = library.create_performance_profile(
                {key: value},
                taus,
                custom_profile_func=score_distribution,
                reps=reps,
                confidence_interval_size=CONFIDENCE,
            )
        profiles[key], intervals[key] = np.asarray(profile[key]), np.asarray(interval[key])
    return profiles, intervals


def iqm_per_step(scores: np.ndarray) -> np.ndarray:
    """IQM over runs and tasks at each step of a `runs x tasks x steps` array: rliable's
    `aggregate_iqm` of each step's slice (by `trimmed_iqm`)."""
    return trimmed_iqm(scores.reshape(-1, scores.shape[-1]))


def iqm_curves(
    scores: Mapping[str, np.ndarray], reps: int = DEFAULT_REPS
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Sample-efficiency curves: IQM per step with stratified-bootstrap 95% CIs."""
    return interval_estimates(scores, iqm_per_step, reps)


def stack_runs(per_task: Sequence[np.ndarray]) -> tuple[np.ndarray, int]:
    """Runs of several tasks as one `runs x tasks ...` array, rliable's layout.

    rliable needs the same run count in every task: a task with more runs than the
    smallest keeps its first ones (lowest seeds). Returns (array, runs left out).
    """
    count = min(len(runs) for runs in per_task)
    left_out = sum(len(runs) - count for runs in per_task)
    return np.stack([np.asarray(runs[:count], dtype=float) for runs in per_task], axis=1), left_out
