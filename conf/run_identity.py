"""Which config keys make a run what it is: fingerprints, config diffs, folder variants.

A run folder records its resolved config (`config.yaml`). Everything in it changes the
results except `PRESENTATION_KEYS`: how progress is shown, how many threads compute
the same numbers, where logs go, which device runs the (same) arithmetic, how often a
bit-exact checkpoint is written, and the labels `env.name` / `budget.name` (a label
names a config; it does not change one). Two runs are the same experiment exactly when
their configs agree outside those keys; a cell (all seeds of one algorithm, scenario and
UAV count) is consistent when its runs share one `fingerprint` (the same, minus seed).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

PRESENTATION_KEYS = (
    "progress",
    "threads",
    "out_dir",
    "device",
    "overwrite",
    "seeds",
    "logger",
    "budget.checkpoint_every",
    "budget.name",
    "env.name",
)
"""Dotted keys (or whole sections) that never change a run's numbers."""

DEFAULTS_AS_ABSENT = {"compile_env": False}
"""Result keys added after runs were recorded, with the value every earlier run had.

A key at that value counts as absent, so a config recorded before the key existed and
one that spells out the default are the same experiment (same fingerprint, no
difference), while any other value (e.g. `compile_env=true`: a compiled env's floats
differ from the eager env's in the last bits) is a difference and a new fingerprint."""

PATH_KEYS = ("algo", "env", "budget", "env.n_uavs", "seed", "seeds")
"""Overrides already spelled out by the run folder's path."""

VARIANT_GROUPS = ("budget", "env", "algo")
"""Path levels that carry the overrides of their section (`algo` carries the rest)."""

MAX_VARIANT_CHARS = 96
ABSENT = "<absent>"


def flatten(config: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"algo": {"lr": 1e-4}} -> {"algo.lr": 1e-4}; lists stay values."""
    flat: dict[str, Any] = {}
    for key, value in config.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat |= flatten(value, f"{dotted}.")
        else:
            flat[dotted] = list(value) if isinstance(value, list | tuple) else value
    return flat


def _is_presentation(key: str) -> bool:
    return any(key == p or key.startswith(f"{p}.") for p in PRESENTATION_KEYS)


def result_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """The flattened config without presentation keys and without `DEFAULTS_AS_ABSENT`
    keys at their default: what decides a run's numbers."""
    return {
        k: v
        for k, v in flatten(config).items()
        if not _is_presentation(k) and not (k in DEFAULTS_AS_ABSENT and v == DEFAULTS_AS_ABSENT[k])
    }


def config_differences(
    recorded: Mapping[str, Any], requested: Mapping[str, Any]
) -> list[tuple[str, Any, Any]]:
    """(key, recorded value, requested value) for every result key that differs."""
    old, new = result_config(recorded), result_config(requested)
    keys = sorted(set(old) | set(new))
    return [
        (k, old.get(k, ABSENT), new.get(k, ABSENT))
        for k in keys
        if old.get(k, ABSENT) != new.get(k, ABSENT)
    ]


class RunConfigMismatch(ValueError):
    """A run folder holds a run of another config; the message lists the differences."""


def _show(value: Any) -> str:
    return json.dumps(value) if not isinstance(value, str) else value


def claim_folder(
    path: Path,
    recorded: Mapping[str, Any],
    requested: Mapping[str, Any],
    overwrite: bool,
    remedy: str,
) -> Path | None:
    """Check that the folder's `recorded` config is the `requested` one.

    Agreeing configs return None. Otherwise `overwrite` renames the folder to
    `<name>.replaced-<time>` and returns that path (nothing is ever deleted), and without
    it `RunConfigMismatch` names every differing key with both values, then `remedy`.
    """
    differences = config_differences(recorded, requested)
    if not differences:
        return None
    if overwrite:
        aside = path.with_name(f"{path.name}.replaced-{time.strftime('%Y%m%d-%H%M%S')}")
        path.rename(aside)
        return aside
    listed = "\n".join(
        f"  {key}: recorded {_show(old)}, requested {_show(new)}" for key, old, new in differences
    )
    raise RunConfigMismatch(
        f"run folder {path} holds a run of another config ({len(differences)} key(s) "
        f"differ):\n{listed}\n{remedy}"
    )


def fingerprint(config: Mapping[str, Any]) -> str:
    """12 hex digits identifying a cell's config: the result keys minus the seed."""
    cell = {k: v for k, v in result_config(config).items() if k != "seed"}
    canonical = json.dumps(cell, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:12]


def _override_key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def _group_of(key: str) -> str:
    section = key.split(".", 1)[0].split("/", 1)[0]
    return section if section in ("budget", "env") else "algo"


def folder_variant(overrides: Iterable[str], group: str) -> str:
    """Suffix for a path level: "" or "@k=v,..." from the task overrides of that section.

    `budget.total_frames=3200` lands on the budget folder, `env.sensor_range=5` on the
    scenario folder, everything else that changes results (`algo.lr=...`, a group
    choice such as `hparams=paper`) on the algorithm folder, so distinct configs never
    share a folder and a tuning study's trials each get their own.
    """
    if group not in VARIANT_GROUPS:
        raise ValueError(f"variant group must be one of {VARIANT_GROUPS}, got {group!r}")
    chosen = sorted(
        str(o)
        for o in overrides
        if _group_of(key := _override_key(str(o))) == group
        and key not in PATH_KEYS
        and not _is_presentation(key)
    )
    if not chosen:
        return ""
    text = ",".join(chosen).replace("/", "_")
    if len(text) > MAX_VARIANT_CHARS:  # keep folder names short and still unique
        digest = hashlib.sha256(text.encode()).hexdigest()[:10]
        text = f"{text[: MAX_VARIANT_CHARS - 11]}~{digest}"
    return f"@{text}"
