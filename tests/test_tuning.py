"""Tuning: the paper's settings one override away, and a resumable Optuna study."""

from __future__ import annotations

import pandas as pd
import pytest
import yaml

from algos.registry import ALGORITHMS, LEARNERS
from benchmarks import tune
from tests.conftest import compose_config

TABLE_1 = {
    "lr": 1e-4,
    "gamma": 0.99,
    "grad_clip": 10.0,
    "batch_episodes": 32,
    "buffer_episodes": 3000,
    "eps_init": 1.0,
    "eps_min": 0.05,
}


@pytest.mark.parametrize("name", LEARNERS)
def test_hparams_paper_gives_every_learner_table_1(name):
    algo = compose_config(f"algo={name}", "hparams=paper").algo
    assert {key: getattr(algo, key) for key in TABLE_1} == TABLE_1
    expected_rule = "soft" if name == "podqn" else "hard"  # Eq. 26 for PODQN, v1's for the rest
    assert algo.target_update == expected_rule


@pytest.mark.parametrize("name", [n for n, cls in ALGORITHMS.items() if not cls.learns])
def test_hparams_paper_leaves_non_learners_alone(name):
    assert (
        compose_config(f"algo={name}", "hparams=paper").algo == compose_config(f"algo={name}").algo
    )


@pytest.mark.parametrize("name", LEARNERS)
def test_each_learners_defaults_are_its_committed_studys_best_values(name):
    """conf/algo/<name>.yaml holds results/tuning/<name>_best.yaml's values (SPEC §7)."""
    best = yaml.safe_load((tune.ROOT / "results" / "tuning" / f"{name}_best.yaml").read_text())
    algo = compose_config(f"algo={name}").algo
    assert best["algo"] == name and best["trials_complete"] == 16
    assert {key: getattr(algo, key) for key in best["values"]} == best["values"]


def test_an_explicit_override_beats_hparams_paper():
    assert compose_config("algo=dqn", "hparams=paper", "algo.lr=0.003").algo.lr == 0.003


def test_tuning_config_composes_for_every_learner():
    for name in LEARNERS:
        cfg = compose_config(f"algo={name}", typed=False)
        assert cfg.algo.name == name
    from hydra import compose, initialize_config_dir

    from tests.conftest import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("tune", overrides=["algo=qmix"], return_hydra_config=True)
    assert cfg.env.name == "search" and cfg.budget.name == "tune"
    assert list(cfg.seeds) == [100, 101] and cfg.seed == 100  # disjoint from seeds 0-4
    assert set(cfg.hydra.sweeper.params) >= {"algo.lr", "algo.updates_per_episode"}


@pytest.mark.xdist_group("sweep")
def test_a_study_resumes_to_its_trial_count_and_exports(tmp_path):
    out, export = tmp_path / "tuning", tmp_path / "export"
    arguments = ["dqn", "--jobs", "1", "--out", str(out), "--export", str(export)]
    smoke = ["budget=smoke", "budget.total_frames=800"]
    assert tune.main([*arguments, "--trials", "2", *smoke]) == 0
    assert tune.finished_trials(out, "dqn") == 2
    assert tune.main([*arguments, "--trials", "2", *smoke]) == 0  # nothing left to run
    assert tune.finished_trials(out, "dqn") == 2
    assert tune.main([*arguments, "--trials", "3", *smoke]) == 0  # one more
    trials = pd.read_csv(export / "dqn_trials.csv")
    assert len(trials) == 3 and set(trials["state"]) == {"COMPLETE"}
    assert trials["value"].between(0, 15).all()
    best = yaml.safe_load((export / "dqn_best.yaml").read_text())
    assert best["best_value"] == pytest.approx(trials["value"].max())
    assert set(best["values"]) >= {"lr", "updates_per_episode", "batch_episodes", "target_update"}
    # Each trial trained both tuning seeds in its own folder.
    assert len(list(out.glob("smoke@*/search/dqn@*/n3/seed100/summary.json"))) == 3
    assert len(list(out.glob("smoke@*/search/dqn@*/n3/seed101/summary.json"))) == 3
