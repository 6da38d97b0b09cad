"""Fields added after the committed grids ran: at their defaults they are the same
experiment as the recorded runs (conf.added_fields, applied by
conf.run_identity.result_config), so a committed folder is skipped, not refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from algos.podqn import ABLATIONS, PODQNConfig
from conf.added_fields import ADDED_DEFAULTS, without_added_defaults
from conf.run_identity import ABSENT, config_differences, fingerprint, result_config
from conf.schema import TrainConfig
from tests.conftest import compose_config

ROOT = Path(__file__).resolve().parents[1]
RECORDED = ROOT / "results/grids/default/search/podqn/n3/seed0"


def test_added_defaults_are_podqns_table_1_values():
    ablations = {key: value for key, value in ADDED_DEFAULTS.items() if key.startswith("algo.")}
    assert {f"algo.{f}": getattr(PODQNConfig(), f) for f in ABLATIONS} == ablations
    assert ADDED_DEFAULTS["compile_env"] is TrainConfig().compile_env is False


def composed_like_the_recorded_run() -> dict:
    cfg = compose_config("algo=podqn", "env=search", "env.n_uavs=3", "threads=1")
    return OmegaConf.to_container(OmegaConf.structured(cfg))


@pytest.mark.skipif(not RECORDED.is_dir(), reason="needs the committed search grid")
def test_a_committed_podqn_run_differs_from_todays_default_only_by_added_defaults():
    recorded = OmegaConf.to_container(OmegaConf.load(RECORDED / "config.yaml"))
    requested = composed_like_the_recorded_run()
    added_to_algo = {key for key in ADDED_DEFAULTS if key.startswith("algo.")}
    assert added_to_algo <= {f"algo.{key}" for key in requested["algo"]}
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
