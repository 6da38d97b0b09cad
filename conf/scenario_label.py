"""A scenario label names one env config: `env.name` may not relabel another one.

A run's scenario folder is `env.name` plus the `env.*` overrides it was launched with
(`conf.run_identity.folder_variant`), and `env.name` is a presentation key (it does not
change a number, so it is not in the fingerprint). Without a check, `env=noisy
env.name=search` writes the noisy sensor's runs into the plain `search/` folder, and the
report then tables them beside plain search's, normalised against its random. So the
label must tell the truth: where `env.name` names a preset (`conf/env/<name>.yaml`), the
env config outside the keys its folder spells out (the explicit `env.*` overrides and
the UAV count) must be that preset's. A name that is no preset's is a label of its own.

The same rule reads a recorded run back (`recorded_label_differences`): a folder copied
from `search@env.detect_prob=0.5/` into `search/` holds a config that is not search's.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from conf.run_identity import ABSENT, canonical_override, flatten, result_config
from envs.config import ConfigError, EnvConfig

PRESETS = Path(__file__).resolve().parent / "env"
UNLABELLED = ("env.name", "env.n_uavs")
"""Env keys a scenario label does not pin: the label itself and the UAV count (its own
path level)."""


@functools.cache
def preset_env(name: str) -> dict[str, Any] | None:
    """{"env": ...}: `conf/env/<name>.yaml` composed on the env schema, or None when no
    preset has that name."""
    path = PRESETS / f"{name}.yaml"
    if not path.is_file() or path.parent != PRESETS:
        return None
    preset = OmegaConf.load(path)
    preset.pop("defaults", None)
    env = OmegaConf.merge(OmegaConf.structured(EnvConfig), preset)
    return {"env": OmegaConf.to_container(env)}


def _env_keys(config: Mapping[str, Any]) -> dict[str, Any]:
    """The env keys that decide a run's numbers (a field added later, at the value runs
    before it had, is left out as `result_config` leaves it out)."""
    return {
        k: v
        for k, v in result_config(config).items()
        if k.startswith("env.") and k not in UNLABELLED
    }


def label_differences(
    config: Mapping[str, Any], name: str, spelled: Iterable[str]
) -> list[tuple[str, Any, Any]]:
    """(key, preset value, config value) for every env key of `config` (a run's record)
    that differs from the preset `name` names, outside the keys in `spelled`."""
    preset = preset_env(name)
    if preset is None:
        return []
    skip = set(spelled)
    theirs, ours = _env_keys(preset), _env_keys(config)
    shown_theirs, shown_ours = flatten(preset), flatten(config)  # what each holds in full
    return [
        (k, shown_theirs.get(k, ABSENT), shown_ours.get(k, ABSENT))
        for k in sorted(set(theirs) | set(ours))
        if k not in skip and theirs.get(k, ABSENT) != ours.get(k, ABSENT)
    ]


def describe(differences: list[tuple[str, Any, Any]], name: str, limit: int = 4) -> str:
    shown = ", ".join(
        f"{key} ({name}: {json.dumps(old)}, here: {json.dumps(new)})"
        for key, old, new in differences[:limit]
    )
    more = len(differences) - limit
    return shown + (f" and {more} more" if more > 0 else "")


def check_env_name(config: Mapping[str, Any], overrides: Iterable[str]) -> None:
    """Refuse a composed config whose `env.name` names a preset its env config is not
    (outside the explicit `env.*` overrides, which its folder name spells out)."""
    name = config["env"]["name"]
    spelled = {o.split("=", 1)[0].lstrip("+~") for o in map(str, overrides)}
    differences = label_differences(config, name, spelled)
    if differences:
        raise ConfigError(
            f"env.name={name} names the preset conf/env/{name}.yaml, but this env config "
            f"differs from it in {describe(differences, name)}: its runs would be filed and "
            f"reported as {name}'s; drop env.name (the folder is then the preset's), or "
            "spell each difference as an env.<key>=<value> override (it lands in the folder name)"
        )


def recorded_label_differences(
    config: Mapping[str, Any], scenario_folder: str
) -> list[tuple[str, Any, Any]] | None:
    """What a recorded run's config (config.yaml) does not share with its scenario folder's
    label: `search@env.apf=false` is search's preset with `env.apf=false`. None when the
    folder's variant was shortened to a digest (its overrides cannot be read back)."""
    name, _, variant = scenario_folder.partition("@")
    parts = [p for p in variant.split(",") if p]
    if any("=" not in p or "~" in p for p in parts):
        return None
    recorded = flatten(config)  # a variant may spell an added field's old value
    differences = []
    for part in parts:
        key = part.split("=", 1)[0]
        if key not in recorded:
            differences.append((key, part.split("=", 1)[1], ABSENT))
        elif canonical_override(f"{key}={_yaml(recorded[key])}") != canonical_override(part):
            differences.append((key, part.split("=", 1)[1], recorded[key]))
    spelled = {p.split("=", 1)[0] for p in parts}
    return differences + label_differences(config, name, spelled)


def _yaml(value: Any) -> str:
    """A recorded value as an override's value (`false`, `0.5`, `[1, 2]`)."""
    return json.dumps(value) if not isinstance(value, str) else value
