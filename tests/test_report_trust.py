"""What the report believes (issue 43): one scenario label is one experiment, summary.json
agrees with the files it summarises, a killed report leaves one whole output set, and
`--last-evals` asks for evaluations a run has."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from conf.scenario_label import check_env_name
from envs.config import ConfigError
from tests.conftest import compose_config

ROOT = Path(__file__).resolve().parents[1]
REPS = 50
NOISY = {"detect_prob": 0.8, "detect_falloff": 0.5, "false_alarm_prob": 0.05}


def _edit_json(path: Path, edit) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


# -- 3: a label is an experiment ------------------------------------------------------------
def test_env_name_naming_another_preset_is_refused_before_any_folder(tmp_path):
    command = [sys.executable, "-m", "benchmarks.train", "algo=random", "budget=smoke",
               "env=noisy", "env.name=search", f"out_dir={tmp_path / 'out'}"]  # fmt: skip
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert result.returncode == 2, result.stderr[-2000:]
    error = result.stderr.strip().splitlines()
    assert len(error) == 1 and "Traceback" not in result.stderr
    assert "env.name=search" in error[0] and "conf/env/search.yaml" in error[0]
    assert "env.detect_prob (search: 1.0, here: 0.8)" in error[0]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "overrides",
    [
        ("env=search", "env.detect_prob=0.5"),  # lands in search@env.detect_prob=0.5
        ("env=noisy",),
        ("env=noisy", "env.name=search", *(f"env.{k}={v}" for k, v in NOISY.items())),
        ("env=noisy", "env.name=my_label"),  # a name no preset has is a label of its own
    ],
)
def test_env_name_agreeing_with_its_preset_outside_the_spelled_keys_is_accepted(overrides):
    config = OmegaConf.to_container(compose_config(*overrides, typed=False), resolve=True)
    check_env_name(config, overrides)


def test_env_name_relabelling_another_preset_is_refused_naming_the_keys():
    overrides = ("env=noisy", "env.name=search", "env.detect_prob=0.8")
    config = OmegaConf.to_container(compose_config(*overrides, typed=False), resolve=True)
    with pytest.raises(ConfigError, match=r"env\.name=search") as caught:
        check_env_name(config, overrides)
    assert "env.detect_falloff" in str(caught.value) and "env.detect_prob" not in str(caught.value)
