"""Scenario presets (conf/env/<name>.yaml) as EnvConfig fields, without Hydra.

The YAML files of `conf/env` are Hydra config-group files: a `defaults:` list naming the
`env_schema` (EnvConfig itself) plus the fields that differ from EnvConfig's defaults. A
plain YAML loader reads them; the `defaults` entry is dropped and EnvConfig fills in and
validates the rest, which is exactly what Hydra's composition of `env=<name>` yields.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import yaml

from envs.config import ConfigError, EnvConfig

ENV_CONF_DIR = Path(__file__).resolve().parents[1] / "conf" / "env"


def scenario_names() -> list[str]:
    """Every preset in conf/env, sorted: dynamic, paper, search, unknown."""
    return sorted(path.stem for path in ENV_CONF_DIR.glob("*.yaml"))


def scenario_fields(name: str) -> dict[str, Any]:
    """The fields that conf/env/<name>.yaml sets (its `defaults` list dropped)."""
    path = ENV_CONF_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown scenario {name!r}; known: {scenario_names()}")
    loaded = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    if not isinstance(loaded, dict):
        raise ConfigError(f"{path} is not a mapping of EnvConfig fields")
    loaded.pop("defaults", None)
    return loaded


def env_config(name: str, **overrides: Any) -> EnvConfig:
    """The validated EnvConfig of scenario `name`, with field overrides (e.g. n_uavs=4)."""
    return EnvConfig.from_kwargs(**{**scenario_fields(name), **overrides})


def env_config_dict(name: str, **overrides: Any) -> dict[str, Any]:
    """Every EnvConfig field of the scenario as a plain dict (what a BenchMARL task holds)."""
    return asdict(env_config(name, **overrides))
