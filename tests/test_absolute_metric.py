"""The absolute metric (benchmarks.report.absolute_metric) on real smoke runs of the trainer."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import torch

from algos.training import components, trainer
from benchmarks.report import absolute_metric, marl_eval
from benchmarks.report.build import build_report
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
    saved = torch.load(run_dir / "best_policy.pt", weights_only=True)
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


def test_a_run_measures_its_absolute_metric_at_its_end_and_the_report_needs_no_checkpoint(
    tmp_path: Path,
) -> None:
    """budget.absolute_episodes at the run's end equals re-evaluating best_policy.pt on as
    many episodes; a report of the run folders without their .pt files still carries it
    (table4, results.csv, marl_eval.json)."""
    sweep = tmp_path / "sweep"
    for algo in ("dqn", "random"):
        cfg = compose_config(f"algo={algo}", "budget=smoke", "budget.absolute_episodes=40")
        summary = trainer.train(cfg, sweep / "paper" / algo / "n3" / "seed0")
        assert summary["absolute"]["episodes"] == 40
    run_dir = sweep / "paper" / "dqn" / "n3" / "seed0"
    summary = json.loads((run_dir / "summary.json").read_text())
    best = torch.load(run_dir / "best_policy.pt", weights_only=True)
    assert summary["absolute"]["policy_frames"] == best["frames"]
    again = absolute_metric.measure(run_dir, 2)  # 2 x 20 evaluation episodes = 40
    assert {m: summary["absolute"][m] for m in again} == pytest.approx(again, abs=0)
    for checkpoint in sweep.rglob("*.pt"):
        checkpoint.unlink()
    build_report(sweep, tmp_path / "out", n_uavs=[3], reps=REPS)
    results = pd.read_csv(tmp_path / "out" / "results.csv").set_index("algo")
    assert results.loc["dqn", "absolute_targets_found"] == pytest.approx(
        summary["absolute"]["targets_found"]
    )
    assert "Targets (absolute)" in (tmp_path / "out" / "table4.md").read_text()
    document = json.loads((tmp_path / "out" / marl_eval.FILE_NAME).read_text())
    assert "absolute_metrics" in document["uav_search"]["paper_n3"]["random"]["run_0"]


def test_budgets_measure_the_absolute_metric_on_ten_times_their_evaluation_episodes():
    for budget in ("default", "paper", "long"):
        cfg = compose_config(f"budget={budget}").budget
        assert cfg.absolute_episodes == 10 * cfg.eval_episodes, budget
    assert compose_config("budget=smoke").budget.absolute_episodes == 0
