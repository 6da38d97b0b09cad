"""The absolute metric (benchmarks.absolute_metric) on real smoke runs of the trainer."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from algos import components, trainer
from benchmarks import absolute_metric, marl_eval
from benchmarks.report import build_report
from tests.conftest import compose_config

REPS = 100


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A learner, random and a reference policy, one smoke run each, in the sweep layout."""
    root = tmp_path_factory.mktemp("absolute")
    for algo in ("dqn", "random", "prior_seek"):
        cfg = compose_config(f"algo={algo}", "budget=smoke", "env.n_uavs=3", "threads=1")
        trainer.train(cfg, root / "paper" / algo / "n3" / "seed0")
    return root


@pytest.mark.parametrize("algo", ["dqn", "prior_seek"])
def test_the_saved_policy_reproduces_the_best_evaluation(sweep: Path, algo: str) -> None:
    """With the trainer's evaluation seed and episode count, re-evaluating the saved policy
    gives the best evaluation exactly (best_policy.pt for a learner; a reference policy's
    one policy is its best). (Not for `random`: its actions are a fresh sample each time.)"""
    run_dir = sweep / "paper" / algo / "n3" / "seed0"
    assert (run_dir / "best_policy.pt").is_file() == (algo == "dqn")
    again = absolute_metric.measure(run_dir, 1, components.EVAL_SEED_OFFSET)
    best = json.loads((run_dir / "summary.json").read_text())["best"]
    assert again == pytest.approx(best, abs=0)


def test_best_policy_is_the_first_best_evaluation(tmp_path: Path) -> None:
    """best_policy.pt holds the frame of the first evaluation with the best (targets, reward)."""
    import torch

    run_dir = tmp_path / "run"
    cfg = compose_config("algo=dqn", "budget=smoke", "budget.total_frames=3200", "threads=1")
    trainer.train(cfg, run_dir)
    rows = pd.read_csv(run_dir / "eval.csv")
    keys = list(zip(rows["targets_found"], rows["episode_reward"], strict=True))
    first_best = rows["frames"][keys.index(max(keys))]
    saved = torch.load(run_dir / "best_policy.pt", weights_only=False)
    assert saved["frames"] == first_best


def test_report_absolute_is_cached_and_exported(
    sweep: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "report"
    build_report(sweep, out, n_uavs=[3], reps=REPS, absolute=True)
    results = pd.read_csv(out / "results.csv").set_index("algo")
    assert results["absolute_targets_found"].notna().all()
    cache = json.loads((out / absolute_metric.CACHE_FILE).read_text())
    assert set(cache) == {f"paper/{a}/n3/seed0" for a in ("dqn", "random", "prior_seek")}
    assert results["absolute_normalised_score"].notna().all()
    assert cache["paper/dqn/n3/seed0"]["episodes_factor"] == 10
    document = json.loads((out / marl_eval.FILE_NAME).read_text())
    absolute = document["uav_search"]["paper_n3"]["dqn"]["run_0"]["absolute_metrics"]
    assert absolute["targets_found"] == [
        pytest.approx(results.loc["dqn", "absolute_targets_found"])
    ]
    table = (out / "table4.md").read_text()
    assert "Targets (absolute)" in table

    def no_measuring(*args, **kwargs):
        raise AssertionError("a cached run was measured again")

    monkeypatch.setattr(absolute_metric, "measure", no_measuring)
    build_report(sweep, out, n_uavs=[3], reps=REPS, absolute=True)
    again = pd.read_csv(out / "results.csv").set_index("algo")
    assert again["absolute_targets_found"].equals(results["absolute_targets_found"])
