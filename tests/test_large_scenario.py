"""The `large` scenario (issue 25) and the cluster plan its reference policies need."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

import algos.training.trainer as trainer
from algos import ALGORITHMS, AlgoConfig, get_algorithm
from algos.prior_clusters import SEEK_RADIUS, cluster_plan, ring, single_linkage
from envs import EnvConfig, UAVSearchEnv
from envs.dynamics import pairwise_offsets
from tests.conftest import CONF_DIR, compose_config, dry_run_commands, make_dry_run

ROOT = Path(__file__).resolve().parents[1]


def large_env_config(n_uavs: int | None = None) -> EnvConfig:
    return compose_config("env=large", *([f"env.n_uavs={n_uavs}"] if n_uavs else [])).env


def test_the_large_preset_is_a_100_by_100_map_of_100_steps_with_10_uavs():
    env = large_env_config()
    assert (env.width, env.height, env.t_limit, env.n_uavs) == (100.0, 100.0, 100, 10)
    assert (env.spawn, env.layout) == ("random", "shifted")


def test_its_targets_are_three_translated_copies_of_table_3_on_the_map():
    listed, determinate = large_env_config().load_targets()
    table_3, table_3_determinate = EnvConfig().load_targets()
    assert listed.shape == (45, 2)
    assert ((listed >= 0) & (listed <= 100)).all()
    for copy in range(3):
        block = slice(15 * copy, 15 * (copy + 1))
        offset = listed[block] - table_3
        assert torch.equal(offset, offset[:1].expand(15, 2))  # one translation per copy
        assert torch.equal(offset[0], offset[0].round())  # by whole units
        assert torch.equal(determinate[block], table_3_determinate)


@pytest.mark.parametrize("n_uavs", [10, 20])
def test_spawns_are_on_the_map_and_apart(n_uavs):
    config = large_env_config(n_uavs)
    env = UAVSearchEnv(num_envs=64, seed=3, **vars(config))
    own = env.reset()["agents", "observation"][..., :2]  # x / width, y / height
    assert own.shape == (64, n_uavs, 2)
    position = own * torch.tensor([config.width, config.height])
    assert ((position >= 0) & (position <= 100)).all()
    _, distances = pairwise_offsets(position)
    apart = distances + torch.eye(n_uavs) * 1e9  # not a UAV against itself
    assert (apart > config.rho0 - 1e-4).all()  # the random spawn's rule, up to float32


def test_twenty_uavs_train_a_smoke_budget(tmp_path):
    smoke = ("budget=smoke", "budget.total_frames=800")  # one batch of 8 episodes, then updates
    cfg = compose_config("env=large", "env.n_uavs=20", "algo=podqn", *smoke)
    summary = trainer.train(cfg, tmp_path)
    assert summary["status"] == "finished" and summary["frames"] == 800 and summary["updates"] > 0
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert (on_disk["scenario"], on_disk["n_uavs"]) == ("large", 20)
    assert 0 <= on_disk["final"]["targets_found"] <= 45
    assert "env.targets_file" in on_disk["inputs"]  # the shipped file's contents, hashed


# -- the cluster plan of prior_seek and oracle -------------------------------------------


def test_single_linkage_chains_near_pairs_and_splits_far_groups():
    points = torch.tensor([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [60.0, 0.0], [61.0, 0.0]])
    assert single_linkage(points, 15.0).tolist() == [0, 0, 0, 1, 1]  # 0-20 chained by 10
    assert single_linkage(points, 5.0).tolist() == [0, 1, 2, 3, 3]


def test_table_3_is_one_cluster_and_the_plan_is_the_single_ring_bit_for_bit():
    listed, _ = EnvConfig().load_targets()
    for n_uavs in (3, 4, 5):
        plan = cluster_plan(listed, n_uavs, link_distance=15.0)
        assert len(plan.members) == 1
        assert torch.equal(plan.goals(listed), listed.mean(dim=0) + ring(n_uavs))


def test_ten_uavs_are_dealt_4_3_3_to_the_large_clusters_each_on_its_own_ring():
    listed, _ = large_env_config().load_targets()
    plan = cluster_plan(listed, 10, link_distance=15.0)
    assert [len(m) for m in plan.members] == [15, 15, 15]
    assert torch.bincount(plan.assignment).tolist() == [4, 3, 3]
    goals = plan.goals(listed)
    centroids = plan.centroids(listed)
    for uav in range(10):
        distance = torch.linalg.vector_norm(goals[uav] - centroids[plan.assignment[uav]])
        assert distance == pytest.approx(SEEK_RADIUS, abs=1e-5)
    # Shifted targets move every goal by the same offset (the oracle follows the layout).
    offset = torch.tensor([-7.5, 12.0])
    torch.testing.assert_close(plan.goals(listed + offset), goals + offset)


@pytest.mark.parametrize("name", ["prior_seek", "oracle"])
def test_prior_seek_and_oracle_use_the_clusters_of_the_targets_file(name):
    config = large_env_config()
    algo = get_algorithm(name)(AlgoConfig(name=name), UAVSearchEnv(num_envs=2, **vars(config)))
    assert len(algo.plan.members) == 3 and algo.plan.assignment.tolist()[:4] == [0, 1, 2, 0]


# -- the large grid: make results-large, here or as a Slurm array ------------------------


def results_large_dry_run(*arguments: str) -> list[str]:
    """The commands `make results-large` would run (STAMP= : never touch the venv)."""
    run = make_dry_run("results-large", *arguments)
    assert run.returncode == 0, run.stderr
    return dry_run_commands(run)


def test_make_results_large_runs_every_entry_at_10_and_20_uavs_as_a_slurm_array():
    """One job per cell (the launcher's array), seeds stacked inside; joblib's n_jobs is
    left out (the default launcher's line is checked by make ablate's dry run)."""
    commands = results_large_dry_run("LAUNCHER=slurm")
    train = next(c for c in commands if "benchmarks.train" in c)
    for part in ("env=large", "env.n_uavs=20,10", "'seeds=[0,1,2]'", "hydra/launcher=slurm"):
        assert part in train, (part, train)
    assert "n_jobs" not in train
    assert set(train.split("algo=", 1)[1].split()[0].split(",")) == set(ALGORITHMS)
    report = next(c for c in commands if "benchmarks.report" in c)
    assert "--n-uavs 20 10" in report and "--out results/large" in report


@pytest.mark.parametrize("launcher", ["submitit_local", "slurm"])
def test_a_large_cell_composes_with_the_cluster_launchers(launcher):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(
            "config",
            overrides=[f"hydra/launcher={launcher}", "env=large", "env.n_uavs=20", "algo=podqn"],
            return_hydra_config=True,
        )
    assert cfg.env.name == "large" and "submitit" in cfg.hydra.launcher._target_.lower()
