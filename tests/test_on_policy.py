"""IPPO and MAPPO (SPEC §10): registry, networks, advantages, learning and exact resume."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import ExplorationType, set_exploration_type

import algos.training.trainer as trainer
from algos.networks import ACTION_KEY, ACTION_VALUE_KEY, OBS_KEY
from algos.ppo import VALUE_KEY, PPOConfig
from algos.registry import ALGORITHMS, LEARNERS, NON_LEARNERS, ON_POLICY, Q_LEARNERS
from algos.training import components
from algos.training.on_policy import advantages
from envs import UAVSearchEnv
from tests.conftest import compose_config, dry_run_commands, make_dry_run
from tests.test_train import interrupted_then_resumed, metrics_only, read_csv

SMALL = ["budget=smoke", "budget.total_frames=3200", "budget.eval_every=800",
         "budget.checkpoint_every=800", "algo.num_envs=16"]  # fmt: skip


def built(name: str, **fields):
    env = UAVSearchEnv(num_envs=4, seed=0)  # the paper preset: 3 UAVs
    return ALGORITHMS[name](PPOConfig(name=name, **fields), env), env


def test_the_registry_knows_both_as_on_policy_learners():
    assert ON_POLICY == ("ippo", "mappo")
    assert set(ON_POLICY) <= set(LEARNERS) and not set(ON_POLICY) & set(Q_LEARNERS)
    assert compose_config("algo=mappo").algo.num_envs == 200


@pytest.mark.parametrize("name", ON_POLICY)
def test_greedy_action_is_the_argmax_of_the_logits(name):
    algo, env = built(name)
    actor = algo.make_actor()
    td = env.reset()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        out = actor(td.clone())
    assert torch.equal(out[ACTION_KEY], out[ACTION_VALUE_KEY].argmax(-1))
    with set_exploration_type(ExplorationType.RANDOM):
        torch.manual_seed(0)
        sampled = torch.stack([actor(td.clone())[ACTION_KEY] for _ in range(50)])
    assert (sampled != out[ACTION_KEY]).any()  # collection samples the Categorical


def test_only_mappos_critic_reads_the_teammates_observations():
    torch.manual_seed(0)
    obs = torch.randn(2, 3, UAVSearchEnv(num_envs=1).obs_dim)
    moved = obs.clone()
    moved[:, 2] += 1.0  # only UAV 2 sees something else
    for name, centralised in (("ippo", False), ("mappo", True)):
        critic = built(name)[0].make_critic()
        values = [critic(TensorDict({OBS_KEY: o}, [2]))[VALUE_KEY] for o in (obs, moved)]
        changed = not torch.allclose(values[0][:, 0], values[1][:, 0])
        assert changed == centralised, name


def test_advantages_expand_the_env_flags_and_scale_rewards_inside_the_loss_only():
    """One step that ends the episode: GAE's value target is the scaled reward exactly,
    the advantage that minus the critic's value, and the batch keeps env-unit rewards."""
    algo, env = built("ippo", gamma=0.9)
    loss = algo.make_loss(algo.make_actor())
    gae = algo.make_advantage(loss)
    obs = torch.randn(1, 1, 3, env.obs_dim)
    reward = torch.tensor([100.0, -30.0, 0.0]).reshape(1, 1, 3, 1)
    flag = torch.ones(1, 1, 1, dtype=torch.bool)
    batch = TensorDict(
        {
            OBS_KEY: obs,
            "next": {
                OBS_KEY: obs + 1,
                ("agents", "reward"): reward.clone(),
                "done": flag,
                "terminated": flag,
            },
        },
        [1, 1],
    )
    out = advantages(batch, gae, reward_scale=0.01)
    assert out["next", "agents", "done"].shape == (1, 1, 3, 1)
    torch.testing.assert_close(out["value_target"], reward * 0.01)
    value = loss.critic_network(TensorDict({OBS_KEY: obs}, [1, 1]))[VALUE_KEY]
    torch.testing.assert_close(out["advantage"], reward * 0.01 - value)
    assert torch.equal(out["next", "agents", "reward"], reward)


@pytest.mark.parametrize(
    ("budget", "envs"), [("default", 80), ("paper", 200), ("smoke", 16), ("long", 160)]
)
def test_a_batch_ends_where_every_learner_is_evaluated(budget, envs):
    """The most envs up to algo.num_envs (200) whose episodes divide the evaluation
    interval: eval_every 4,000 frames = 80 episodes, 50,000 = 1,000, 800 = 16, 8,000 = 160."""
    cfg = compose_config("algo=ippo", f"budget={budget}")
    assert components.collection_envs(cfg) == envs
    assert components.collection_envs(compose_config("algo=dqn", f"budget={budget}")) == (
        cfg.budget.num_envs
    )
    assert components.collection_envs(compose_config("algo=ippo", "algo.num_envs=7")) == 5
    one_batch = compose_config("algo=ippo", "budget.total_frames=1000", "budget.eval_every=4000")
    assert components.collection_envs(one_batch) == 20  # never more than the whole budget


@pytest.mark.slow
def test_ippo_learns_on_search_with_a_fixed_seed(tmp_path):
    """200,000 frames (20 batches of 200 envs, about 20 s on one core): measured 6.3 ->
    12.0 targets (random: about 7); the bound leaves room for another machine's drift."""
    cfg = compose_config(
        "algo=ippo", "env=search", "budget.total_frames=200000", "budget.eval_every=50000"
    )
    summary = trainer.train(cfg, tmp_path)
    found = [float(row["targets_found"]) for row in read_csv(tmp_path / "eval.csv")]
    assert summary["updates"] == 20 * 5 * 4
    assert max(found[-2:]) >= found[0] + 3 and max(found[-2:]) >= 10


@pytest.mark.parametrize("name", ON_POLICY)
def test_interrupted_run_resumes_to_the_uninterrupted_result(name, tmp_path, monkeypatch):
    reference, resumed = interrupted_then_resumed([f"algo={name}", *SMALL], tmp_path, monkeypatch)
    assert resumed["final"] == reference["final"] and resumed["updates"] == reference["updates"]


def test_seeds_side_by_side_equal_single_runs(tmp_path):
    overrides = ["algo=ippo", *SMALL]
    single = trainer.train(compose_config(*overrides, "seed=1"), tmp_path / "single")
    both = trainer.train_seeds(
        compose_config(*overrides, "seed=0", "seeds=[0,1]"),
        {0: tmp_path / "pair" / "seed0", 1: tmp_path / "pair" / "seed1"},
    )
    assert both[1]["final"] == single["final"]
    assert metrics_only(read_csv(tmp_path / "pair" / "seed1" / "eval.csv")) == metrics_only(
        read_csv(tmp_path / "single" / "eval.csv")
    )


def test_the_paper_budget_grid_trains_the_on_policy_learners_and_reports_them_apart():
    train, report = (
        c for c in dry_run_commands(make_dry_run("results-paper-budget")) if "benchmarks." in c
    )
    rows = ",".join([*ON_POLICY, *NON_LEARNERS])  # the table's ends and ceiling too
    assert f"algo={rows} env=unknown" in train and "budget=paper" in train
    assert "out_dir=results/grids" in train and "'seeds=[0,1,2]'" in train
    assert "-m benchmarks.report results/grids/paper --seeds 0 1 2" in report
    assert report.endswith(f"--scenarios unknown --out results/paper-budget --algos {rows}")
