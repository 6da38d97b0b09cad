"""Which config keys make a run what it is: fingerprints, config diffs, folder variants.

A run folder records its resolved config (`config.yaml`). Everything in it changes the
results except `PRESENTATION_KEYS`: how progress is shown, how many threads compute
the same numbers, where logs go, which device runs the (same) arithmetic, how often a
bit-exact checkpoint is written, and the labels `env.name` / `budget.name` (a label
names a config; it does not change one). Two runs are the same experiment exactly when
their configs agree outside those keys; a cell (all seeds of one algorithm, scenario and
UAV count) is consistent when its runs share one `fingerprint` (the same, minus seed).

A config's values are not all of its identity: a file it names (the targets file) can
change under the same path. `input_digests` hashes the contents of every such file, and
the run records them under `inputs` in config.yaml and summary.json, so a changed file is
a difference like any other key ("inputs.env.targets_file") and changes the fingerprint.
A config that names no file records no `inputs` (the shipped default targets file is
identified by the package version), so runs recorded before this key existed keep their
identity.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from omegaconf import OmegaConf

from conf.added_fields import without_added_defaults

PRESENTATION_KEYS = (
    "progress",
    "threads",
    "out_dir",
    "device",
    "overwrite",
    "seeds",
    "stack_update",
    "logger",
    "budget.checkpoint_every",
    "budget.absolute_episodes",  # a measurement after training, in summary.json only
    "budget.name",
    "env.name",
)
"""Dotted keys (or whole sections) that never change a run's numbers."""

PATH_KEYS = ("algo", "env", "budget", "env.n_uavs", "seed", "seeds")
"""Overrides already spelled out by the run folder's path."""

VARIANT_GROUPS = ("budget", "env", "algo")
"""Path levels that carry the overrides of their section (`algo` carries the rest)."""

MAX_VARIANT_CHARS = 96
ABSENT = "<absent>"
INPUTS_KEY = "inputs"
"""Top-level config key of the digests of the files the config names (`input_digests`)."""


def file_digest(path: str | Path) -> str:
    """ "sha256:<hex>" of a file's bytes."""
    digest = hashlib.sha256()
    with Path(path).expanduser().open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return f"sha256:{digest.hexdigest()}"


def input_digests(files: Mapping[str, str]) -> dict[str, str]:
    """{dotted config key: digest} for every named file ({"env.targets_file": path})."""
    from envs.config import ConfigError  # lazily: envs imports torch

    digests = {}
    for key, path in sorted(files.items()):
        if not path:
            continue
        try:
            digests[key] = file_digest(path)
        except OSError as error:  # missing or unreadable: the config names a file it lacks
            reason = error.strerror or error
            raise ConfigError(f"{key} {str(path)!r} cannot be read ({reason})") from None
    return digests


def run_record(cfg: Any) -> dict[str, Any]:
    """What a run of the typed config `cfg` records in its config.yaml: the config as a
    plain dict, plus the digests of the files it names (their contents are part of what
    the run is)."""
    record = OmegaConf.to_container(OmegaConf.structured(cfg))
    if inputs := input_digests(cfg.input_files()):
        record[INPUTS_KEY] = inputs
    return record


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
    """The flattened config without presentation keys: what decides a run's numbers.

    Keys added after runs were recorded are left out while they hold the value those runs
    had (`conf.added_fields`), so a finished folder of the same experiment is still
    skipped, not refused, and its cell keeps its fingerprint."""
    flat = {k: v for k, v in flatten(config).items() if not _is_presentation(k)}
    return without_added_defaults(flat)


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
    listed = "\n".join(_describe(key, old, new) for key, old, new in differences)
    raise RunConfigMismatch(
        f"run folder {path} holds a run of another config ({len(differences)} key(s) "
        f"differ):\n{listed}\n{remedy}"
    )


def _describe(key: str, old: Any, new: Any) -> str:
    prefix = f"{INPUTS_KEY}."
    if key.startswith(prefix):  # the file a config key names changed under the same path
        return (
            f"  the contents of the file {key[len(prefix) :]} names: recorded {_show(old)}, "
            f"now {_show(new)}"
        )
    return f"  {key}: recorded {_show(old)}, requested {_show(new)}"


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


def canonical_override(text: str) -> str:
    """One spelling per override, whichever way it was typed or launched.

    A multirun job sees its overrides re-rendered by the sweeper (`algo.recurrent=false`
    becomes `algo.recurrent=False`, `algo.lr=1e-3` becomes `algo.lr=0.001`) while a single
    run sees them as typed; both get the sweeper's rendering here, with booleans in YAML's
    lower case, so the same config names the same folder either way.
    """
    try:
        override = OverridesParser.create().parse_override(text)
        if override.is_sweep_override() or override.is_delete():
            return text
        value = override.value()
        rendered = (
            str(value).lower() if isinstance(value, bool) else override.get_value_element_as_str()
        )
    except HydraException:  # not an override (a label part): leave it as it is
        return text
    return f"{override.get_key_element()}={rendered}"


def canonical_label(label: str) -> str:
    """`podqn@algo.recurrent=False` spelled as its folder is: `podqn@algo.recurrent=false`."""
    algo, _, variant = label.partition("@")
    if not variant:
        return label
    return f"{algo}@{','.join(canonical_override(part) for part in variant.split(','))}"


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
        canonical_override(str(o))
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
