"""Seeds side by side (`algos.training.trainer.train_seeds`): the same runs as single runs, no
cross-talk between seeds, resumable, and the vmapped update equals the loss modules'."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

import algos.training.cell as cell_module
import algos.training.stacked as stacked_module
import algos.training.trainer as trainer
from algos.losses import batch_tensors, gru_sequence
from algos.registry import Q_LEARNERS, get_algorithm
from algos.training import components
from algos.training.preemption import Preempted
from algos.training.stacked import StackedUpdate
from tests.conftest import compose_config

# smoke budget: 4 batches of 8 episodes, learning from the first; 2 updates per episode
# gives 16 updates per batch and 64 in all, of which the first 48 (3 batches) are compared
SMOKE = ["budget=smoke", "algo.updates_per_episode=2", "algo.batch_episodes=4"]
COMPARED_BATCHES = 3


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


def single_and_stacked(algo: str, tmp_path: Path, seeds=(0, 1), extra=()):
    overrides = [f"algo={algo}", *SMOKE, *extra]
    singles = {s: tmp_path / "single" / f"seed{s}" for s in seeds}
    for seed, path in singles.items():
        trainer.train(compose_config(*overrides, f"seed={seed}"), path)
    stacked = {s: tmp_path / "stacked" / f"seed{s}" for s in seeds}
    trainer.train_seeds(compose_config(*overrides), stacked)
    return singles, stacked


@pytest.mark.parametrize("algo", ["dqn", "dueling_dqn", "qmix", "podqn"])
def test_each_seed_of_a_stacked_run_matches_its_single_run(algo, tmp_path):
    # the vmapped stack against single runs (auto's choice has its own test, below)
    singles, stacked = single_and_stacked(algo, tmp_path, extra=["stack_update=vmap"])
    for seed in singles:
        one, many = singles[seed], stacked[seed]
        assert (one / "config.yaml").read_text() == (many / "config.yaml").read_text()
        rows_one, rows_many = read_csv(one / "train.csv"), read_csv(many / "train.csv")
        assert [r["updates"] for r in rows_one] == [r["updates"] for r in rows_many]
        assert {r["update_mode"] for r in rows_one} == {"direct"}
        assert {r["update_mode"] for r in rows_many} == {"vmap"}
        assert int(rows_one[COMPARED_BATCHES - 1]["updates"]) == 48
        for a, b in zip(rows_one[:COMPARED_BATCHES], rows_many[:COMPARED_BATCHES], strict=True):
            assert math.isclose(float(a["loss"]), float(b["loss"]), rel_tol=1e-4), (seed, a, b)
        summary_one = json.loads((one / "summary.json").read_text())
        summary_many = json.loads((many / "summary.json").read_text())
        assert summary_one.keys() == summary_many.keys()
        assert summary_one["fingerprint"] == summary_many["fingerprint"]
        assert summary_one["seed"] == summary_many["seed"] == seed
        assert {p.name for p in one.iterdir()} == {p.name for p in many.iterdir()}
    # and the two seeds are not copies of each other
    losses = [read_csv(stacked[s] / "train.csv")[0]["loss"] for s in stacked]
    assert losses[0] != losses[1]


@pytest.mark.parametrize("algo", ["dqn", "podqn"])
def test_seeds_updated_one_after_another_train_as_the_vmapped_stack(algo, tmp_path):
    """stack_update=loop: each seed's loss in turn, one backward. Bit-identical to vmap for
    the feed-forward learners; for PODQN (whose vmapped ops round differently) within
    1e-4 over the first 48 updates. Not a result key: the fingerprint is the same."""
    runs = {}
    for mode in ("vmap", "loop"):
        paths = {s: tmp_path / mode / f"seed{s}" for s in (0, 1)}
        trainer.train_seeds(compose_config(f"algo={algo}", *SMOKE, f"stack_update={mode}"), paths)
        runs[mode] = paths
    for seed in (0, 1):
        rows = {mode: read_csv(paths[seed] / "train.csv") for mode, paths in runs.items()}
        assert {r["update_mode"] for r in rows["loop"]} == {"loop"}
        losses = {
            mode: [float(r["loss"]) for r in mode_rows[1:]] for mode, mode_rows in rows.items()
        }
        if algo == "dqn":
            assert losses["loop"] == losses["vmap"]
        else:
            for a, b in zip(losses["loop"][:COMPARED_BATCHES], losses["vmap"], strict=False):
                assert math.isclose(a, b, rel_tol=1e-4), (seed, a, b)
        summaries = [json.loads((p[seed] / "summary.json").read_text()) for p in runs.values()]
        assert summaries[0]["fingerprint"] == summaries[1]["fingerprint"]


@pytest.mark.parametrize(
    "algo, loop_cost, chosen", [("dqn", 1.0, "loop"), ("dqn", 1.8, "vmap"), ("podqn", 1.0, "vmap")]
)
def test_auto_takes_loop_only_where_it_is_bitwise_vmap_and_clearly_faster(
    algo, loop_cost, chosen, tmp_path, monkeypatch
):
    """stack_update=auto runs the first update both ways and keeps loop only where it gives
    bitwise vmap's losses and gradients and is clearly faster (`LOOP_MARGIN`). On a clock
    where loop costs half of vmap's 2.0, DQN (bitwise equal) takes loop and PODQN (last
    bits differ) stays vmap; at 1.8 (a near tie) DQN stays vmap too. Either way the whole
    run is vmap's, bit for bit, apart from wall times."""
    clock = [0.0]
    losses = stacked_module.StackedUpdate.losses

    def timed_losses(self, batch):
        clock[0] += 2.0 if self.vmap else loop_cost
        return losses(self, batch)

    monkeypatch.setattr(stacked_module.StackedUpdate, "losses", timed_losses)
    monkeypatch.setattr(stacked_module, "time", SimpleNamespace(perf_counter=lambda: clock[0]))
    runs = {}
    for mode in ("vmap", "auto"):
        paths = {s: tmp_path / mode / f"seed{s}" for s in (0, 1)}
        trainer.train_seeds(compose_config(f"algo={algo}", *SMOKE, f"stack_update={mode}"), paths)
        runs[mode] = paths

    def numbers(path: Path, name: str) -> list[dict[str, str]]:
        timing = ("wall_time_s", "frames_per_s", "updates_per_s", "update_mode")
        return [{k: v for k, v in r.items() if k not in timing} for r in read_csv(path / name)]

    for seed in (0, 1):
        vmap, auto = runs["vmap"][seed], runs["auto"][seed]
        assert {r["update_mode"] for r in read_csv(auto / "train.csv")} == {chosen}
        for name in ("train.csv", "eval.csv"):
            assert numbers(auto, name) == numbers(vmap, name), (seed, name)


def test_a_seed_trains_the_same_beside_any_other_seed(tmp_path):
    """No cross-talk: seed 0's numbers do not depend on which seed shares its stack."""
    overrides = ["algo=podqn", *SMOKE]
    runs = {}
    for partner in (1, 7):
        paths = {0: tmp_path / f"with{partner}" / "seed0", partner: tmp_path / f"p{partner}"}
        trainer.train_seeds(compose_config(*overrides), paths)
        runs[partner] = read_csv(paths[0] / "train.csv")
    assert [r["loss"] for r in runs[1]] == [r["loss"] for r in runs[7]]


def test_a_stacked_run_interrupted_by_a_signal_resumes_to_the_uninterrupted_one(
    tmp_path, monkeypatch
):
    overrides = ["algo=dqn", *SMOKE, "budget.eval_every=400", "budget.checkpoint_every=800"]
    paths = {s: tmp_path / "reference" / f"seed{s}" for s in (0, 1)}
    reference = trainer.train_seeds(compose_config(*overrides), paths)
    real_evaluate = cell_module.evaluate
    calls = {"n": 0}

    def signal_in_the_second_seeds_evaluation(*args, **kwargs):
        calls["n"] += 1
        # seeds 0 and 1 evaluate at frames 0, 400, 800, 1200: the signal lands in seed 1's
        # evaluation at 1200, after seed 0 has recorded that batch without a checkpoint
        if calls["n"] == 8:
            os.kill(os.getpid(), signal.SIGUSR2)
        return real_evaluate(*args, **kwargs)

    monkeypatch.setattr(cell_module, "evaluate", signal_in_the_second_seeds_evaluation)
    resumed_paths = {s: tmp_path / "resumed" / f"seed{s}" for s in (0, 1)}
    with pytest.raises(Preempted):
        trainer.train_seeds(compose_config(*overrides), resumed_paths)
    monkeypatch.setattr(cell_module, "evaluate", real_evaluate)
    frames = {s: read_csv(p / "eval.csv")[-1]["frames"] for s, p in resumed_paths.items()}
    assert len(set(frames.values())) == 1, frames  # both seeds stopped at the same frame
    resumed = trainer.train_seeds(compose_config(*overrides), resumed_paths)
    for seed in (0, 1):
        assert resumed[seed]["final"] == reference[seed]["final"]
        assert resumed[seed]["updates"] == reference[seed]["updates"]


def test_stacked_seeds_that_diverge_are_marked_failed_and_named(tmp_path):
    paths = {s: tmp_path / f"seed{s}" for s in (0, 1)}
    with pytest.raises(components.DivergenceError) as info:
        trainer.train_seeds(compose_config("algo=podqn", *SMOKE, "algo.lr=1e30"), paths)
    for path in paths.values():
        assert str(path) in str(info.value)
        summary = json.loads((path / "summary.json").read_text())
        assert summary["status"] == "failed" and "non-finite" in summary["reason"]


def test_gru_sequence_equals_nn_gru():
    torch.manual_seed(0)
    gru = torch.nn.GRU(5, 7, batch_first=True)
    x = torch.randn(4, 9, 5)
    torch.testing.assert_close(gru_sequence(x, gru), gru(x)[0])


def learners_with_one_batch(cfg, seeds=(0, 1)) -> list[tuple]:
    """(algorithm, buffer, loss, target updater, optimizer) per seed, each built as a cell
    builds it and its buffer holding one collected batch of 8 episodes."""
    parts = []
    for seed in seeds:
        torch.manual_seed(seed)
        env = components.make_env(cfg, 8, seed, "cpu")
        spec = get_algorithm(cfg.algo.name)(cfg.algo, env)
        actor, _, policy = components.make_policy(spec, "cpu")
        buffer = components.make_replay_buffer(cfg, spec, "cpu")
        loss, updater, optimizer = components.make_learner(cfg, spec, actor, "cpu")
        collector = components.make_collector(
            components.with_transforms(env, spec), policy, 8 * cfg.env.t_limit, 1, "cpu"
        )
        buffer.extend(components.replay_episodes(next(iter(collector)), spec))
        collector.shutdown()
        parts.append((spec, buffer, loss, updater, optimizer))
    return parts


@pytest.mark.parametrize("algo", Q_LEARNERS)  # the vmapped TD update
def test_the_vmapped_loss_of_each_seed_equals_its_loss_module(algo):
    cfg = compose_config(f"algo={algo}", "budget=smoke", "algo.batch_episodes=4")
    parts = learners_with_one_batch(cfg)
    stack = StackedUpdate(parts[0][0], cfg, *[[p[i] for p in parts] for i in (2, 4, 3)])
    samples = [components.sample_batch(p[0], p[1], cfg) for p in parts]
    expected = torch.stack([p[2](sample)["loss"] for p, sample in zip(parts, samples, strict=True)])
    tensors = [batch_tensors(sample, parts[0][0]) for sample in samples]
    batch = {k: torch.stack([t[k] for t in tensors]) for k in tensors[0]}
    torch.testing.assert_close(stack.vmapped_losses(stack.params, stack.targets, batch), expected)


def test_a_seed_that_diverges_leaves_the_stack_and_the_others_train_on_unchanged(
    tmp_path, monkeypatch
):
    """One seed's non-finite loss (a poisoned reward in its 20th batch) fails that seed
    only; the stack is rebuilt from the others' exported state, so seed 0 ends exactly as
    it does beside a healthy partner."""
    overrides = ["algo=dqn", *SMOKE]
    healthy = {s: tmp_path / "healthy" / f"seed{s}" for s in (0, 1)}
    trainer.train_seeds(compose_config(*overrides), healthy)
    real_sample = cell_module.Cell.sample
    calls = {"seed1": 0}

    def poisoned_for_seed_1(cell):
        batch = real_sample(cell)
        if cell.cfg.seed == 1:
            calls["seed1"] += 1
            if calls["seed1"] == 20:  # in the second batch of updates
                batch["reward"] = torch.full_like(batch["reward"], float("inf"))
        return batch

    monkeypatch.setattr(cell_module.Cell, "sample", poisoned_for_seed_1)
    paths = {s: tmp_path / "poisoned" / f"seed{s}" for s in (0, 1)}
    with pytest.raises(components.DivergenceError) as info:
        trainer.train_seeds(compose_config(*overrides), paths)
    assert str(paths[1]) in str(info.value) and str(paths[0]) not in str(info.value)
    failed = json.loads((paths[1] / "summary.json").read_text())
    assert failed["status"] == "failed" and "non-finite" in failed["reason"]
    survivor = json.loads((paths[0] / "summary.json").read_text())
    reference = json.loads((healthy[0] / "summary.json").read_text())
    assert survivor["status"] == "finished" and survivor["updates"] == reference["updates"]
    learning = ("frames", "updates", "loss", "epsilon")  # not the timings
    rows, reference_rows = read_csv(paths[0] / "train.csv"), read_csv(healthy[0] / "train.csv")
    assert [[r[k] for k in learning] for r in rows] == [
        [r[k] for k in learning] for r in reference_rows
    ]
    assert survivor["final"] == reference["final"]
