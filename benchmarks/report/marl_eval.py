"""Every run of a sweep in marl-eval's JSON schema (instadeepai/marl-eval; BenchMARL
writes the same), so the community's tools read our sweeps as they read theirs:

    {env_name: {task_name: {algo_name: {run_name: {
        "step_<i>": {"step_count": <int>, "<metric>": [<number>, ...]},   # i = 0, 1, ...
        ...,
        "absolute_metrics": {"<metric>": [<number>, ...]}}}}}}

Here env_name is `uav_search`, task_name `<scenario>_n<k>` (variant suffixes kept),
algo_name the run-folder label, run_name `run_<seed>`, one step per row of eval.csv with
`step_count` its environment frames. marl-eval's lists hold one value per evaluation
episode; eval.csv keeps only each evaluation's mean, so every list holds that one mean
(marl-eval averages a step's list, so its numbers are the same). `absolute_metrics` is
written only for runs whose absolute metric was measured (`report --absolute`), and its
list holds the mean over the 10x episodes. The package itself (`id-marl-eval`) pins
pandas 1.4 and does not install beside this stack, so the schema is written and checked
here (`validate`).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

from algos.training.run_folder import METRICS
from benchmarks.report.sweep_runs import FinishedRun, RunKey

FILE_NAME = "marl_eval.json"
ENV_NAME = "uav_search"
ABSOLUTE = "absolute_metrics"
STEP_KEY = re.compile(r"step_\d+")
RUN_KEY = re.compile(r"run_\d+")


def task_name(key: RunKey) -> str:
    """`<scenario>_n<k>`: marl-eval's task, one per scenario and UAV count."""
    return f"{key.scenario}_n{key.n_uavs}"


def _number(value: float) -> float | None:
    """A JSON-safe number: NaN (a metric the run predates) becomes null."""
    return None if math.isnan(value) else float(value)


def export(
    runs: Sequence[FinishedRun], absolute: Mapping[RunKey, Mapping[str, float]] | None = None
) -> dict[str, Any]:
    """The marl-eval document of `runs` (sorted, so the file is the same bit for bit)."""
    document: dict[str, Any] = {ENV_NAME: {}}
    for run in sorted(runs, key=lambda r: r.key):
        tasks = document[ENV_NAME].setdefault(task_name(run.key), {})
        steps: dict[str, Any] = {}
        for index, row in enumerate(run.curve.itertuples(index=False)):
            step: dict[str, Any] = {"step_count": int(row.frames)}
            step |= {m: [_number(getattr(row, m))] for m in METRICS}
            steps[f"step_{index}"] = step
        measured = (absolute or {}).get(run.key)
        if measured:
            steps[ABSOLUTE] = {m: [_number(measured[m])] for m in METRICS if m in measured}
        tasks.setdefault(run.key.algo, {})[f"run_{run.key.seed}"] = steps
    return document


def dumps(document: Mapping[str, Any]) -> bytes:
    """The document as UTF-8 JSON bytes (NaN never written: it is not JSON)."""
    validate(document)
    return (json.dumps(document, indent=1, sort_keys=False, allow_nan=False) + "\n").encode()


def _fail(path: Sequence[str], problem: str) -> None:
    raise ValueError(f"marl-eval JSON at {'/'.join(path) or '<root>'}: {problem}")


def _check_metrics(path: list[str], metrics: Any) -> None:
    for name, values in metrics.items():
        if not isinstance(values, list) or not values:
            _fail([*path, name], "a metric must be a non-empty list of numbers")
        for value in values:
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, int | float)
            ):
                _fail([*path, name], f"{value!r} is not a number")


def validate(document: Any) -> None:
    """Raise ValueError naming the first place where `document` breaks the schema."""
    if not isinstance(document, dict) or not document:
        _fail([], "expected a non-empty object of environments")
    for env, tasks in document.items():
        if not isinstance(tasks, dict) or not tasks:
            _fail([env], "expected a non-empty object of tasks")
        for task, algos in tasks.items():
            if not isinstance(algos, dict) or not algos:
                _fail([env, task], "expected a non-empty object of algorithms")
            for algo, runs in algos.items():
                if not isinstance(runs, dict) or not runs:
                    _fail([env, task, algo], "expected a non-empty object of runs")
                for run, steps in runs.items():
                    path = [env, task, algo, run]
                    if not RUN_KEY.fullmatch(run) or not isinstance(steps, dict):
                        _fail(path, "expected run_<n> holding an object of steps")
                    step_names = [s for s in steps if s != ABSOLUTE]
                    if not step_names:
                        _fail(path, "a run needs at least one step_<i>")
                    for step in step_names:
                        values = steps[step]
                        if not STEP_KEY.fullmatch(step) or not isinstance(values, dict):
                            _fail([*path, step], "expected step_<i> holding an object")
                        count = values.get("step_count")
                        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
                            _fail([*path, step], "step_count must be a non-negative integer")
                        _check_metrics(
                            [*path, step], {k: v for k, v in values.items() if k != "step_count"}
                        )
                    if ABSOLUTE in steps:
                        if not isinstance(steps[ABSOLUTE], dict):
                            _fail([*path, ABSOLUTE], "expected an object of metrics")
                        _check_metrics([*path, ABSOLUTE], steps[ABSOLUTE])
