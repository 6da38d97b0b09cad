"""Config fields added after runs were recorded, with the value those runs had.

A run folder's config.yaml lists the fields that existed when it ran. A field added later
whose default is what every earlier run did (PODQN's ablation switches, SPEC §9: Table 1
by default, and the default network is built draw for draw as before) changes no number:
a recorded config without the key and a new one with it at that value are the same
experiment. `without_added_defaults` drops such keys from a flattened result config, so
applied in `conf.run_identity.result_config` it keeps default runs' fingerprints those
of the committed grids and lets a finished folder be skipped instead of refused.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

ADDED_DEFAULTS: dict[str, Any] = {
    "algo.front_end": "conv",
    "algo.dueling": True,
    "algo.double": True,
    "algo.recurrent": True,
    # Not bit-identical to the eager env (its floats differ in the last bits), so a result
    # key; off, it is the eager env every committed run used.
    "compile_env": False,
    # The compiled loss (not bit-identical either); off, every committed run's eager one.
    "compile_update": False,
    # SPEC §8 (issue 24): the realism axes, every one off as the v2 env was.
    "env.detect_prob": 1.0,
    "env.detect_falloff": 0.0,
    "env.false_alarm_prob": 0.0,
    "env.comm_range": None,
    "env.comm_delay": 0,
    "env.wind_speed": 0.0,
    "env.wind_direction": None,
    "env.wind_gust": 0.0,
    "env.obstacles_file": "",
    "env.a_obs": 5.0,
    "env.r_obs": 10.0,
}
"""Dotted key -> the value every run recorded before the key existed."""


def without_added_defaults(flat: Mapping[str, Any]) -> dict[str, Any]:
    """`flat` (dotted keys) without the added keys that hold their pre-existing value."""
    return {
        key: value
        for key, value in flat.items()
        if not (key in ADDED_DEFAULTS and value == ADDED_DEFAULTS[key])
    }
