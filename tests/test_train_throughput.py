"""The training-throughput benchmark's quick mode runs and writes a well-formed CSV, and its
plain-PyTorch reference update computes the learners' own losses."""

from __future__ import annotations

import csv
import math

import pytest
import torch

from algos.losses import batch_tensors
from algos.registry import get_algorithm
from algos.training import components
from algos.training.stacked import StackedUpdate
from benchmarks.perf import train_throughput
from benchmarks.perf.update_reference import ReferenceUpdate, TensorReplay
from tests.conftest import compose_config

RATES = ("frames_per_s", "updates_per_s", "ref_updates_per_s", "s_per_1k_episodes")
RATIOS = ("real_over_ref", "sample_ms", "ref_sample_ms", "compute_real_over_ref")


def test_quick_mode_writes_positive_rates_beside_the_reference(tmp_path):
    out = tmp_path / "bench" / "train_throughput.csv"
    returned = train_throughput.main(["--quick", "--threads", "1", "2", "--out", str(out)])
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == train_throughput.CSV_COLUMNS
    assert [(row["algo"], row["n_uavs"], row["threads"]) for row in rows] == [
        ("dqn", "3", "1"), ("podqn", "3", "1"), ("dqn", "3", "2"), ("podqn", "3", "2"),
    ]  # fmt: skip
    assert len(returned) == len(rows)
    for row in rows:
        assert int(row["updates_timed"]) == 2 and int(row["batches_timed"]) == 1
        for key in RATES + RATIOS:
            value = float(row[key])
            assert math.isfinite(value) and value > 0, (row["algo"], key, value)
        real, ref = float(row["updates_per_s"]), float(row["ref_updates_per_s"])
        assert math.isclose(float(row["real_over_ref"]), ref / real, rel_tol=0.02, abs_tol=0.01)
        collect, update = (
            float(row["collect_s_per_1k_episodes"]),
            float(row["update_s_per_1k_episodes"]),
        )
        assert math.isclose(float(row["s_per_1k_episodes"]), collect + update, abs_tol=0.02)


def test_random_has_no_update_rate_and_only_collection_time(tmp_path):
    out = tmp_path / "random.csv"
    (row,) = train_throughput.main(["--quick", "--algos", "random", "--out", str(out)])
    assert row["frames_per_s"] > 0 and math.isnan(row["updates_per_s"])
    assert all(math.isnan(row[key]) for key in ("ref_updates_per_s", *RATIOS))
    assert row["update_s_per_1k_episodes"] == 0 and row["s_per_1k_episodes"] > 0
    assert "nan" in out.read_text()


def test_profile_prints_a_top_table(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(train_throughput, "PROFILE_ABOVE", 0.0)  # profile every cell
    train_throughput.main(
        ["--quick", "--algos", "dqn", "--profile", "--out", str(tmp_path / "p.csv")]
    )
    out = capsys.readouterr().out
    assert "profile of the real update, dqn n=3" in out and "tottime" in out


@pytest.mark.parametrize("algo", ["dqn", "double_dqn", "dueling_dqn", "vdn", "qmix", "podqn"])
def test_reference_loss_equals_the_learners_loss_on_the_same_batch(algo):
    """Same modules, weights and batch: the plain update computes the real loss, and its
    sampler gives batches of the real shapes."""
    cfg = compose_config(f"algo={algo}", "budget=smoke", "algo.reward_scale=0.5")
    env = components.make_env(cfg, cfg.budget.num_envs, 0, torch.device("cpu"))
    spec = get_algorithm(algo)(cfg.algo, env)
    actor, exploration, policy = components.make_policy(spec, "cpu")
    exploration.eps.fill_(1.0)
    buffer = components.make_replay_buffer(cfg, spec, "cpu")
    loss_module, target_updater, optimizer = components.make_learner(cfg, spec, actor, "cpu")
    frames = cfg.budget.num_envs * cfg.env.t_limit
    collector = components.make_collector(
        components.with_transforms(env, spec), policy, frames, 4, "cpu"
    )
    for batch in collector:
        buffer.extend(components.replay_episodes(batch, spec))
    collector.shutdown()
    stack = StackedUpdate.single(spec, cfg, loss_module, optimizer, target_updater)
    for _ in range(3):  # the target net now differs from the online one
        components.update(spec, buffer, stack, cfg)
    stack.export(0, loss_module, optimizer, target_updater)
    reference = ReferenceUpdate(spec, loss_module, cfg)
    batch = components.sample_batch(spec, buffer, cfg)
    real = loss_module(batch)["loss"].detach()
    torch.testing.assert_close(reference.loss(batch_tensors(batch, spec)).detach(), real)

    replay = TensorReplay(buffer, spec, cfg.algo.batch_episodes, cfg.env.t_limit)
    sampled = replay.sample()
    for key, value in batch_tensors(batch, spec).items():
        assert sampled[key].shape == value.shape and sampled[key].dtype == value.dtype, key
    before = [p.detach().clone() for p in reference.params]
    assert math.isfinite(reference.step(sampled).item())
    assert any(not torch.equal(a, b) for a, b in zip(before, reference.params, strict=True))


def test_on_policy_rows_sit_beside_the_q_learners_in_one_run(tmp_path):
    """`--algos dqn,ippo`: one table, both rows with env-only and end-to-end frames/s for
    their own batch (16 envs for DQN, IPPO's 200); IPPO's end to end is its collection
    plus its PPO epochs, and it has no replay-buffer columns."""
    out = tmp_path / "mixed.csv"
    dqn, ippo = train_throughput.main(
        ["--quick", "--algos", "dqn,ippo", "--batches", "1", "--out", str(out)]
    )
    assert (dqn["num_envs"], ippo["num_envs"]) == (16, 200)
    for row in (dqn, ippo):
        assert 0 < row["end_to_end_frames_per_s"] <= row["frames_per_s"]
        assert row["env_only_frames_per_s"] > 0
    assert ippo["updates_timed"] == 5 * 4  # one batch's epochs x minibatches
    assert all(math.isnan(ippo[key]) for key in ("ref_updates_per_s", *RATIOS))
    per_1k = ippo["collect_s_per_1k_episodes"] + ippo["update_s_per_1k_episodes"]
    assert math.isclose(ippo["s_per_1k_episodes"], per_1k, abs_tol=0.02)
    assert [row["algo"] for row in csv.DictReader(out.open())] == ["dqn", "ippo"]
