"""The seven algorithms: construction, networks against Table 1, recurrent consistency."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch
from tensordict.nn import TensorDictSequential
from torch import nn
from torchrl.data import LazyTensorStorage, SliceSampler, TensorDictReplayBuffer
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import HardUpdate, SoftUpdate

from algos import ALGORITHMS, get_algorithm
from algos.losses import TDParams
from algos.networks import Conv1dFeatures, DuelingHead
from algos.registry import LEARNERS
from algos.training.components import first_episodes, with_transforms
from envs import UAVSearchEnv

ACTION_VALUE = ("agents", "action_value")


def build(name: str, n_uavs: int = 3, num_envs: int = 4, **env_kwargs):
    env = UAVSearchEnv(num_envs=num_envs, n_uavs=n_uavs, seed=0, **env_kwargs)
    algo_cls = get_algorithm(name)
    algo = algo_cls(algo_cls.config_class(name=name), env)
    return algo, with_transforms(env, algo)


def test_registry_starts_with_the_papers_seven_in_table_order():
    assert list(ALGORITHMS) == [
        "random", "dqn", "double_dqn", "dueling_dqn", "vdn", "qmix", "podqn",
        "ippo", "mappo",  # SPEC §10: on-policy learners
        "keep_yaw", "prior_seek", "lawnmower",  # SPEC §6 reference policies, after the paper's
        "oracle",  # SPEC §9: the ceiling
    ]  # fmt: skip
    with pytest.raises(ValueError, match=r"algo\.name must be one of .*podqn"):
        get_algorithm("ppo")


def test_make_reads_the_grid_from_the_registry_cli():
    """`python -m algos grid` (the Makefile's ALGOS): every entry once, slowest learners first."""
    run = subprocess.run(
        [sys.executable, "-W", "error::RuntimeWarning", "-m", "algos", "grid"],
        capture_output=True, text=True, check=True, timeout=120,
    )  # fmt: skip
    names = run.stdout.strip().split(",")
    assert sorted(names) == sorted(ALGORITHMS)
    assert names[: len(LEARNERS)] == list(reversed(LEARNERS))
    bad = subprocess.run([sys.executable, "-m", "algos", "gird"], capture_output=True, text=True)
    assert bad.returncode != 0 and "grid|learners" in bad.stderr


@pytest.mark.parametrize("name", list(ALGORITHMS))
def test_every_entry_declares_what_tables_plots_and_configs_need(name):
    cls = ALGORITHMS[name]
    assert cls.name == name and cls.display_name
    assert cls.colour.startswith("#") and len(cls.colour) == 7
    config = cls.config_class(name=name)
    config.validate()
    assert not (cls.reference and cls.learns), "reference policies do not learn"


def test_an_eighth_algorithm_is_one_class_away(monkeypatch):
    """Registering an entry is enough for the Hydra group, the report and the plots."""
    from algos import registry
    from algos.dqn import DQN
    from benchmarks.report import paper_numbers, plots
    from tests.conftest import compose_config

    class WideDQN(DQN):
        name = "wide_dqn"
        display_name = "Wide DQN"

    monkeypatch.setitem(registry.ALGORITHMS, "wide_dqn", WideDQN)
    from conf.schema import register_configs

    register_configs(registry.ALGORITHMS)
    cfg = compose_config("algo=wide_dqn_schema", "algo.hidden_sizes=[128,128]")
    assert type(cfg.algo).__name__ == "FeedForwardConfig" and cfg.algo.hidden_sizes == [128, 128]
    assert paper_numbers.display_name("wide_dqn") == "Wide DQN"
    assert paper_numbers.paper_value("targets_found", 3, "wide_dqn") is None
    assert plots._algo_style("wide_dqn", 0).colour == WideDQN.colour


@pytest.mark.parametrize("name", list(ALGORITHMS))
@pytest.mark.parametrize("n_uavs", [1, 3, 5])
def test_actor_acts_for_every_uav(name, n_uavs):
    algo, env = build(name, n_uavs=n_uavs)
    actor = algo.make_actor()
    td = actor(env.reset())
    action = td.get(("agents", "action"))
    assert action.shape == (4, n_uavs)
    assert action.min() >= 0 and action.max() <= 2
    if algo.learns:
        assert td.get(ACTION_VALUE).shape == (4, n_uavs, 3)


def test_conv1d_widths_follow_table_1():
    # obs=paper, n=3: 15 inputs -> conv1 (k4, s2) -> 6 -> conv2 (k3, s1, p1) -> 6.
    assert Conv1dFeatures(15).out_features == 6
    assert Conv1dFeatures(15)(torch.zeros(7, 3, 15)).shape == (7, 3, 6)
    assert Conv1dFeatures(25).out_features == 11  # n = 5
    assert Conv1dFeatures(5).out_features == 1  # obs=local leaves a single feature


def test_podqn_network_is_table_1():
    algo, _ = build("podqn")
    net = algo.make_network()
    linears = [m for m in net.modules() if isinstance(m, nn.Linear)]
    convs = [m for m in net.modules() if isinstance(m, nn.Conv1d)]
    grus = [m for m in net.modules() if isinstance(m, nn.GRU)]
    assert [(c.in_channels, c.out_channels, c.kernel_size, c.stride, c.padding) for c in convs] == [
        (1, 4, (4,), (2,), (0,)),
        (4, 1, (3,), (1,), (1,)),
    ]
    assert [(lin.in_features, lin.out_features) for lin in linears] == [
        (6, 16), (16, 64), (64, 64), (64, 1), (64, 3),
    ]  # fmt: skip
    assert len(grus) == 1 and grus[0].hidden_size == 64 and grus[0].input_size == 64


@pytest.mark.parametrize("n_uavs", [3, 4, 5])
def test_podqn_conv_features_are_alive_at_initialisation(n_uavs, capsys):
    """No conv output is 0 for every observation on any of 20 seeds (SPEC §7).

    With a ReLU after the 1-channel conv2, 8 of these 20 seeds had dead conv units (at
    n=3, 4 of them every unit: a constant policy). The linear layers keep their ReLU; their
    dead units are only counted, and printed.
    """
    env = UAVSearchEnv(num_envs=16, n_uavs=n_uavs, seed=0, spawn="random")
    with torch.no_grad():
        rollout = env.rollout(50, break_when_any_done=False)  # random actions: varied obs
    obs = rollout.get(("agents", "observation")).reshape(-1, env.obs_dim)
    algo = get_algorithm("podqn")(get_algorithm("podqn").config_class(name="podqn"), env)
    dead = {"conv": 0, "linear_16": 0, "linear_64": 0}
    for seed in range(20):
        torch.manual_seed(seed)
        conv, linear_16, relu_16, linear_64, relu_64 = algo.make_network()[0].module
        with torch.no_grad():
            features = conv(obs)
            hidden_16 = relu_16(linear_16(features))
            hidden_64 = relu_64(linear_64(hidden_16))
        for key, out in zip(dead, (features, hidden_16, hidden_64), strict=True):
            dead[key] += int((out == 0).all(dim=0).sum())
    with capsys.disabled():
        print(f"\nPODQN n={n_uavs}, 20 seeds, units dead at init: {dead}")
    assert dead["conv"] == 0


def test_dueling_head_is_mean_subtracted():
    head = DuelingHead(8, 3)
    features = torch.randn(10, 8)
    q = head(features)
    advantage = head.advantage(features)
    value = head.value(features)
    torch.testing.assert_close(q.mean(-1, keepdim=True), value)
    torch.testing.assert_close(q - q.mean(-1, keepdim=True), advantage - advantage.mean(-1, True))


def test_losses_and_target_updates_match_the_spec_table():
    for name, double, updater in [
        ("dqn", False, HardUpdate), ("double_dqn", True, HardUpdate),
        ("dueling_dqn", False, HardUpdate), ("podqn", True, SoftUpdate),
    ]:  # fmt: skip
        algo, _ = build(name)
        loss = algo.make_loss(algo.make_actor())
        assert algo.double_dqn is double and isinstance(loss, TDParams), name
        assert isinstance(algo.make_target_updater(loss), updater), name
    for name in ("vdn", "qmix"):
        algo, _ = build(name)
        assert algo.team_reward and algo.recurrent
        loss = algo.make_loss(algo.make_actor())
        assert isinstance(loss, TDParams) and loss.has_mixer and not algo.double_dqn
        assert isinstance(algo.make_target_updater(loss), HardUpdate), name


def test_soft_update_moves_target_by_tau():
    algo, _ = build("podqn")
    loss = algo.make_loss(algo.make_actor())
    updater = algo.make_target_updater(loss)
    online = loss.value_network_params.flatten_keys()
    target = loss.target_value_network_params.flatten_keys()
    key = next(iter(online.keys()))
    with torch.no_grad():
        online[key].add_(1.0)
    before = target[key].clone()
    updater.step()
    torch.testing.assert_close(target[key], before + 0.05 * (online[key] - before))


@pytest.mark.parametrize("name", ["podqn", "vdn", "qmix"])
def test_recurrent_q_values_recomputed_over_stored_slices_equal_collection(name, tmp_path):
    """Q-values from the replay buffer's slices (recurrent mode) == those acted on.

    One target near the middle and half-random actions give episodes of many lengths,
    so slices are padded and the padding mask must come back with the sample.
    """
    targets = tmp_path / "one_target.csv"
    targets.write_text("id,determinate,x,y\n1,true,20,22\n")
    torch.manual_seed(0)
    algo, env = build(name, num_envs=16, targets_file=str(targets))
    actor = algo.make_actor()
    exploration = algo.make_exploration()
    exploration.eps.fill_(0.5)
    with torch.no_grad():
        rollout = env.rollout(60, policy=TensorDictSequential(actor, exploration),
                              break_when_any_done=False)  # fmt: skip
    rollout.set(("collector", "traj_ids"), _traj_ids(rollout))
    episodes = first_episodes(rollout)
    assert len(set(episodes.get(("next", "stats", "episode_length"))[
        episodes.get(("next", "done"))].tolist())) > 2  # fmt: skip
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(10_000),
        sampler=SliceSampler(
            slice_len=50,
            traj_key=("collector", "traj_ids"),
            strict_length=False,
            output_layout="batch_time",
        ),
        batch_size=16 * 50,
    )
    buffer.extend(episodes)
    sample = buffer.sample()
    stored = sample.get(ACTION_VALUE).clone()
    mask = sample.get(("collector", "mask"))
    assert not mask.all(), "the sample should contain padded (short) episodes"
    recomputed = sample.exclude(ACTION_VALUE, ("agents", "memory"))
    with torch.no_grad(), set_recurrent_mode(True):
        actor(recomputed)
    torch.testing.assert_close(recomputed.get(ACTION_VALUE)[mask], stored[mask])


def test_recurrent_mode_resets_hidden_state_at_episode_starts():
    torch.manual_seed(0)
    algo, env = build("podqn", num_envs=2)
    actor = algo.make_actor()
    with torch.no_grad():
        rollout = env.rollout(120, policy=actor, break_when_any_done=False)  # > 2 episodes
    assert rollout.get("is_init").sum() >= 4
    with torch.no_grad(), set_recurrent_mode(True):
        recomputed = actor(rollout.exclude(ACTION_VALUE).clone())
    torch.testing.assert_close(recomputed.get(ACTION_VALUE), rollout.get(ACTION_VALUE))


def _traj_ids(rollout):
    """Collector-style trajectory ids: a new id at every episode start of every row."""
    starts = rollout.get("is_init").squeeze(-1).long()
    per_row = starts.cumsum(-1)
    rows = torch.arange(rollout.shape[0]).unsqueeze(-1) * 1000
    return per_row + rows
