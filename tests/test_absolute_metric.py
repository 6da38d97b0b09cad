"""The absolute metric (benchmarks.absolute_metric) on real smoke runs of the trainer."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from algos import trainer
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
def test_the_checkpoint_reproduces_the_final_evaluation(sweep: Path, algo: str) -> None:
    """With the trainer's evaluation seed and episode count, re-evaluating checkpoint.pt
    gives the final evaluation exactly: it is the final policy that gets measured.
    (Not for `random`, whose actions come from torch's RNG: a fresh sample each time.)"""
    run_dir = sweep / "paper" / algo / "n3" / "seed0"
    again = absolute_metric.measure(run_dir, 1, trainer.EVAL_SEED_OFFSET)
    final = json.loads((run_dir / "summary.json").read_text())["final"]
    assert again == pytest.approx(final, abs=0)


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
