"""Fields added after the committed grids ran: at their defaults they are the same
experiment as the recorded runs (conf.added_fields, applied by
conf.run_identity.result_config), so a committed folder is skipped, not refused."""

from __future__ import annotations

import json
from dataclasses import fields as dataclass_fields
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from algos.podqn import ABLATIONS, PODQNConfig
from conf.added_fields import ADDED_DEFAULTS, without_added_defaults
from conf.run_identity import ABSENT, config_differences, fingerprint, result_config
from conf.schema import TrainConfig
from envs import EnvConfig
from tests.conftest import compose_config

ROOT = Path(__file__).resolve().parents[1]
RECORDED = ROOT / "results/grids/default/search/podqn/n3/seed0"


def added(section: str) -> dict:
    return {k: v for k, v in ADDED_DEFAULTS.items() if k.startswith(f"{section}.")}


def test_added_defaults_are_podqns_table_1_values():
    assert {f"algo.{f}": getattr(PODQNConfig(), f) for f in ABLATIONS} == added("algo")
    assert ADDED_DEFAULTS["compile_env"] is TrainConfig().compile_env is False
    assert ADDED_DEFAULTS["compile_update"] is TrainConfig().compile_update is False


def test_added_env_defaults_are_every_realism_field_off():
    """SPEC §8 (issue 24): every field added to EnvConfig since the grids ran is listed with
    its default, the value that leaves the env v2's (tests/test_env_defaults_v2.py)."""
    v2_fields = set(OmegaConf.load(RECORDED / "config.yaml")["env"]) if RECORDED.is_dir() else None
    defaults = EnvConfig()
    expected = {
        f"env.{f.name}": getattr(defaults, f.name)
        for f in dataclass_fields(EnvConfig)
        if v2_fields is None or f.name not in v2_fields
    }
    if v2_fields is None:  # without the grid, check the listed ones only
        expected = {k: v for k, v in expected.items() if k in ADDED_DEFAULTS}
    assert added("env") == expected


def composed_like_the_recorded_run() -> dict:
    cfg = compose_config("algo=podqn", "env=search", "env.n_uavs=3", "threads=1")
    return OmegaConf.to_container(OmegaConf.structured(cfg))


@pytest.mark.skipif(not RECORDED.is_dir(), reason="needs the committed search grid")
def test_a_committed_podqn_run_differs_from_todays_default_only_by_added_defaults():
    recorded = OmegaConf.to_container(OmegaConf.load(RECORDED / "config.yaml"))
    requested = composed_like_the_recorded_run()
    assert set(added("algo")) <= {f"algo.{key}" for key in requested["algo"]}
    assert set(added("env")) <= {f"env.{key}" for key in requested["env"]}
    assert requested["compile_env"] is False
    assert config_differences(recorded, requested) == []
    summary = json.loads((RECORDED / "summary.json").read_text())
    assert fingerprint(requested) == summary["fingerprint"]
    # Dropped only at their default: a variant is another experiment.
    variant = requested | {"algo": {**requested["algo"], "front_end": "linear"}}
    assert config_differences(recorded, variant) == [("algo.front_end", ABSENT, "linear")]
    assert "algo.front_end" in result_config(variant)


@pytest.mark.parametrize(("key", "value"), [(f"algo.{k}", v) for k, v in ABLATIONS.items()])
def test_an_ablation_is_never_dropped(key, value):
    assert without_added_defaults({key: value}) == {key: value}


@pytest.mark.parametrize(
    ("key", "value"),
    [("env.detect_prob", 0.8), ("env.comm_range", 15.0), ("env.obstacles_file", "x.csv")],
)
def test_a_switched_on_realism_field_is_never_dropped(key, value):
    assert without_added_defaults({key: value}) == {key: value}
