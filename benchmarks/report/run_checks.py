"""What the report checks before it believes a run folder, beyond its format.

summary.json is a digest of the other files, and a digest can be edited: its final and
best evaluations are recomputed from eval.csv (`conf.run_format.summary_metrics`, the
trainer's own rule) and its fingerprint from config.yaml (`conf.run_identity.fingerprint`),
and a disagreement makes the folder corrupt (`check_recorded`). Frames and row counts
against the CSVs are `RunFolder.incomplete`'s.

A scenario label is one experiment: every run the report shows under one label has the
env config of every other (across cells, not only within one) and the one the label
names (`conf.scenario_label`), or the report is refused (`sweep_runs.check_scenarios`,
on `env_identity`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from conf.run_format import METRICS, summary_metrics
from conf.run_identity import INPUTS_KEY, fingerprint, result_config
from conf.scenario_label import UNLABELLED


class RecordProblem(ValueError):
    """What is wrong with a run folder's records (`sweep_runs.load_run` names the folder)."""


REL_TOL = ABS_TOL = 1e-6
"""Float32 values round-trip through JSON and CSV text; anything wider is an edit."""
COUNTERS = ("episodes", "updates")
"""summary.json counters that eval.csv's last row (at the final frame) also records."""


def read_config(run_dir: Path) -> dict[str, Any]:
    """config.yaml as plain data (the safe loader: a run folder is shared data)."""
    try:
        config = _safe_yaml((run_dir / "config.yaml").read_text("utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        problem = str(error).replace("\n", " ")
        raise RecordProblem(f"config.yaml cannot be read ({problem})") from error
    if not isinstance(config, dict):
        raise RecordProblem("config.yaml is not a mapping")
    return config


def _safe_yaml(text: str) -> Any:
    """`yaml.safe_load`, through libyaml's C SafeLoader where PyYAML was built with it (the
    same plain data, faster over the 1,223 committed configs a report may read). Never a
    loader that builds Python objects: a run folder is shared data."""
    if hasattr(yaml, "CSafeLoader"):
        return yaml.load(text, Loader=yaml.CSafeLoader)  # the C build of SafeLoader
    return yaml.safe_load(text)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float | int) and isinstance(b, float | int):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return math.isclose(a, b, rel_tol=REL_TOL, abs_tol=ABS_TOL)
    return a == b


def check_recorded(
    config: Mapping[str, Any], summary: Mapping[str, Any], curve: pd.DataFrame
) -> None:
    """Refuse a summary.json that disagrees with the files it summarises, naming the field."""
    recorded = fingerprint(config)
    if recorded != summary["fingerprint"]:
        raise RecordProblem(
            f"config.yaml has fingerprint {recorded}, summary.json says "
            f"{summary['fingerprint']}: one of them was edited or copied from another run",
        )
    final, best = summary_metrics(curve.to_dict("records"))
    last = curve.iloc[-1]
    where = {"final": f"last row (frame {int(last['frames'])})", "best": "best row"}
    for group, computed in (("final", final), ("best", best)):
        for metric in METRICS:
            claimed = summary[group].get(metric, math.nan)  # absent: the run predates it
            if not _same(claimed, computed[metric]):
                raise RecordProblem(
                    f"summary.json {group}.{metric} is {claimed!r} but eval.csv's "
                    f"{where[group]} says {computed[metric]!r}",
                )
    for counter in COUNTERS:
        if counter in summary and not _same(summary[counter], float(last[counter])):
            raise RecordProblem(
                f"summary.json {counter} is {summary[counter]!r} but eval.csv's last row "
                f"says {last[counter]:g}",
            )


def env_identity(config: Mapping[str, Any]) -> dict[str, Any]:
    """The env keys (and env file digests) that decide a run's numbers, without the UAV
    count (a column of the table, not part of the scenario)."""
    return {
        k: v
        for k, v in result_config(config).items()
        if (k.startswith("env.") or k.startswith(f"{INPUTS_KEY}.env.")) and k not in UNLABELLED
    }
