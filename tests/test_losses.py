"""The one TD loss (algos.losses): recurrent targets against a step-by-step replay of the
stored episodes (SPEC §7), feed-forward losses against TorchRL's DQNLoss, and a new
target rule through the `bootstrap_value` hook alone."""

from __future__ import annotations

import copy
import dataclasses
import math
from types import SimpleNamespace

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import LazyTensorStorage, SliceSampler, TensorDictReplayBuffer
from torchrl.objectives import HardUpdate

from algos import LearnerConfig, get_algorithm, losses
from algos.dqn import DQN
from algos.losses import TEAM_VALUE_KEY, TDParams, batch_tensors
from algos.training import components
from algos.training.components import replay_episodes, with_transforms
from algos.training.stacked import StackedUpdate
from envs import UAVSearchEnv

OBS = ("agents", "observation")
HIDDEN = ("agents", "rnn_hidden")
ACTION_VALUE = ("agents", "action_value")
T_LIMIT = 50
RECURRENT = ["podqn", "vdn", "qmix"]


def sampled(name: str, tmp_path, num_envs: int = 12, **config):
    """(algo, a sampled [B, T_LIMIT] batch with short padded episodes, the buffer)."""
    targets = tmp_path / "one_target.csv"
    targets.write_text("id,determinate,x,y\n1,true,20,22\n")  # episodes of many lengths
    torch.manual_seed(0)
    env = UAVSearchEnv(num_envs=num_envs, n_uavs=3, seed=0, targets_file=str(targets))
    algo_cls = get_algorithm(name)
    algo = algo_cls(algo_cls.config_class(name=name, **config), env)
    env = with_transforms(env, algo)
    actor, exploration = algo.make_actor(), algo.make_exploration()
    exploration.eps.fill_(0.5)
    with torch.no_grad():
        rollout = env.rollout(
            T_LIMIT + 10, policy=TensorDictSequential(actor, exploration), break_when_any_done=False
        )
    rollout.set(("collector", "traj_ids"), traj_ids(rollout))
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(10_000),
        sampler=SliceSampler(
            slice_len=T_LIMIT,
            traj_key=("collector", "traj_ids"),
            strict_length=False,
            output_layout="batch_time",
        ),
        batch_size=num_envs * T_LIMIT,
    )
    buffer.extend(replay_episodes(rollout, algo))
    return algo, buffer.sample(), buffer


def traj_ids(rollout) -> torch.Tensor:
    """Collector-style trajectory ids: a new id after every episode end of every row."""
    done = rollout.get(("next", "done")).squeeze(-1).long()
    per_row = torch.cat([torch.zeros_like(done[:, :1]), done[:, :-1]], dim=1).cumsum(-1)
    return per_row + torch.arange(done.shape[0]).unsqueeze(-1) * 1000


def copy_of(module: nn.Module, params) -> nn.Module:
    """`module` (freshly built) holding a copy of `params`."""
    TensorDict.from_module(module).data.update_(params.data)
    return module


def replay(actor, seq: torch.Tensor, hidden_size: int) -> torch.Tensor:
    """Q-values along `seq` [B, S, n, F], one step at a time, hidden carried from step 0."""
    rows, steps, n = seq.shape[:3]
    hidden = torch.zeros(rows, n, 1, hidden_size)
    values = []
    for t in range(steps):
        td = TensorDict(
            {OBS: seq[:, t], HIDDEN: hidden, "is_init": torch.full((rows, 1), t == 0)},
            batch_size=[rows],
        )
        actor(td)
        values.append(td.get(ACTION_VALUE))
        hidden = td.get(("next", *HIDDEN))
    return torch.stack(values, dim=1)


def fresh_mixer(algo) -> TensorDictModule:
    in_keys = [("agents", "chosen_action_value"), *(["state"] if algo.uses_state else [])]
    return TensorDictModule(algo.make_mixer(), in_keys=in_keys, out_keys=[TEAM_VALUE_KEY])


def mix(mixer, values: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
    td = TensorDict(
        {("agents", "chosen_action_value"): values, "state": state}, batch_size=values.shape[:2]
    )
    return mixer(td).get(TEAM_VALUE_KEY)


@pytest.mark.parametrize("name", RECURRENT)
def test_td_targets_equal_a_step_by_step_replay_of_the_stored_episodes(name, tmp_path):
    algo, batch, _ = sampled(name, tmp_path)
    mask = batch.get(("collector", "mask"))
    lengths = mask.sum(-1)
    assert (lengths < T_LIMIT).any() and (lengths == T_LIMIT).any(), "short and full episodes"
    assert all(mask[b, : int(n)].all() for b, n in enumerate(lengths)), "padding comes last"
    terminated = batch.get(("next", "terminated")).squeeze(-1) & mask
    truncated = batch.get(("next", "truncated")).squeeze(-1) & mask
    assert terminated.any() and truncated.any(), "both ways an episode ends"
    loss = algo.make_loss(algo.make_actor())
    assert isinstance(loss, TDParams)
    with torch.no_grad():  # a target network unlike the online one, or the test is weak
        for name_ in ("target_value_network_params", "target_mixer_network_params"):
            if hasattr(loss, name_):
                getattr(loss, name_).apply(lambda p: p.add_(0.1 * torch.randn_like(p)))
    with torch.no_grad():
        chosen, target = loss.td_terms(batch)
    torch.testing.assert_close(batch_tensors(batch, algo)["mask"], mask)

    # The stored episodes as they happened: o_0..o_{L-1}, then the final next observation.
    obs, next_obs = batch.get(OBS), batch.get(("next", *OBS))
    seq = torch.cat([obs, torch.zeros_like(obs[:, :1])], dim=1)
    for b, n in enumerate(lengths.tolist()):
        seq[b, n] = next_obs[b, n - 1]
    online = copy_of(algo.make_actor(), loss.value_network_params)
    target_net = copy_of(algo.make_actor(), loss.target_value_network_params)
    hidden = algo.config.rnn_hidden
    with torch.no_grad():
        q_online, q_target = replay(online, seq, hidden), replay(target_net, seq, hidden)
        # What the v1 loss bootstrapped from: the target net started at o_1 from zeros.
        q_zeroed = replay(target_net, seq[:, 1:], hidden)
    action = batch.get(("agents", "action")).unsqueeze(-1)
    expected_chosen = q_online[:, :-1].gather(-1, action)
    if algo.team_reward:
        next_value = q_target[:, 1:].max(-1, keepdim=True).values
        stale_value = q_zeroed.max(-1, keepdim=True).values
        online_mixer = copy_of(fresh_mixer(algo), loss.mixer_network_params)
        target_mixer = copy_of(fresh_mixer(algo), loss.target_mixer_network_params)
        state, next_state = batch.get("state", None), batch.get(("next", "state"), None)
        if state is None:  # VDN stores no state; its mixer does not read one
            state = next_state = torch.zeros(*batch.shape, 1)
        with torch.no_grad():
            expected_chosen = mix(online_mixer, expected_chosen, state)
            next_value = mix(target_mixer, next_value, next_state)
            stale_value = mix(target_mixer, stale_value, next_state)
        reward, alive = batch.get(("next", "reward")), ~batch.get(("next", "terminated"))
    else:  # PODQN: double DQN, the online argmax at o_{t+1}
        greedy = q_online[:, 1:].argmax(-1, keepdim=True)
        next_value = q_target[:, 1:].gather(-1, greedy)
        stale_value = q_zeroed.gather(-1, greedy)
        reward = batch.get(("next", "agents", "reward"))
        alive = ~batch.get(("next", "terminated")).unsqueeze(-2)
    gamma = algo.config.gamma
    expected = (reward + gamma * alive * next_value).squeeze(-1)
    stale = (reward + gamma * alive * stale_value).squeeze(-1)
    torch.testing.assert_close(chosen[mask], expected_chosen.squeeze(-1)[mask])
    torch.testing.assert_close(target[mask], expected[mask])
    assert not torch.allclose(stale[mask], expected[mask], atol=1e-3), "the test sees the bug"


@pytest.mark.parametrize("name", RECURRENT)
@pytest.mark.parametrize("seeds", [1, 2])
def test_an_update_runs_two_gru_passes(name, seeds, tmp_path, monkeypatch):
    """Online and target, each once over o_0..o_T: one seed through `nn.GRU`, seeds
    side by side (vmapped) through `gru_sequence`."""
    algo, _, buffer = sampled(name, tmp_path)
    loss = algo.make_loss(algo.make_actor())
    optimizer = torch.optim.Adam(loss.parameters(), lr=1e-4)
    cfg = SimpleNamespace(algo=dataclasses.replace(algo.config, batch_episodes=12))
    stack = StackedUpdate(algo, cfg, [loss] * seeds, [optimizer] * seeds, [HardUpdate(loss)])
    lengths = []
    if seeds == 1:
        stack.q.network.gru.register_forward_hook(
            lambda _, args, __: lengths.append(args[0].shape[1])
        )
    else:
        real_gru = losses.gru_sequence
        monkeypatch.setattr(
            losses, "gru_sequence", lambda x, g: lengths.append(x.shape[1]) or real_gru(x, g)
        )
    batch = batch_tensors(components.sample_batch(algo, buffer, cfg), algo)
    stack.step({key: torch.stack([value] * seeds) for key, value in batch.items()})
    assert lengths == [T_LIMIT + 1, T_LIMIT + 1]


@pytest.mark.parametrize("name", RECURRENT)
def test_padded_steps_contribute_nothing(name, tmp_path):
    algo, batch, _ = sampled(name, tmp_path)
    loss = algo.make_loss(algo.make_actor())
    mask = batch.get(("collector", "mask"))
    garbage = batch.clone()
    for key in (("next", "reward"), ("next", "agents", "reward")):
        garbage.get(key)[~mask] = float("nan")
    garbage.get(("next", *OBS))[~mask] = 1e6
    torch.testing.assert_close(loss(garbage)["loss"], loss(batch)["loss"])
    assert torch.isfinite(loss(garbage)["loss"])


@pytest.mark.parametrize("name", RECURRENT)
def test_hard_update_copies_every_target_parameter(name, tmp_path):
    algo, _, _ = sampled(name, tmp_path, num_envs=2)
    loss = algo.make_loss(algo.make_actor())
    updater = HardUpdate(loss, value_network_update_interval=1)
    with torch.no_grad():
        loss.value_network_params.apply(lambda p: p.add_(1.0))
        if algo.team_reward:
            loss.mixer_network_params.apply(lambda p: p.add_(1.0))
    updater.step()
    names = ["value_network_params"] + (["mixer_network_params"] if algo.team_reward else [])
    for name_ in names:
        online = getattr(loss, name_).flatten_keys()
        target = getattr(loss, f"target_{name_}").flatten_keys()
        for key, value in online.items():
            torch.testing.assert_close(target[key], value)


LEARNERS = ["dqn", "double_dqn", "dueling_dqn", "vdn", "qmix", "podqn"]
REWARDS = (("next", "reward"), ("next", "agents", "reward"))


@pytest.mark.parametrize("name", LEARNERS)
def test_reward_scale_c_equals_scale_one_on_rewards_times_c(name, tmp_path):
    algo, batch, _ = sampled(name, tmp_path, num_envs=6)
    actor = algo.make_actor()
    scaled = copy.copy(algo)
    scaled.config = dataclasses.replace(algo.config, reward_scale=0.05)
    scaled_loss, plain_loss = scaled.make_loss(actor), algo.make_loss(actor)
    scaled_loss.load_state_dict(plain_loss.state_dict())  # the same mixer, if any
    stored = {key: batch.get(key).clone() for key in REWARDS}
    times_c = batch.clone()
    for key in REWARDS:
        times_c.set(key, times_c.get(key) * 0.05)
    expected = plain_loss(times_c)["loss"]
    torch.testing.assert_close(scaled_loss(batch)["loss"], expected)
    assert not torch.allclose(plain_loss(batch)["loss"], expected), "the scale is applied"
    for key in REWARDS:  # the replay data keeps the env's units
        torch.testing.assert_close(batch.get(key), stored[key], rtol=0, atol=0)


@pytest.mark.parametrize("value", [0.0, -1.0, float("inf"), float("nan")])
def test_reward_scale_must_be_finite_and_positive(value):
    with pytest.raises(ValueError, match="reward_scale"):
        LearnerConfig(name="dqn", reward_scale=value).validate()


def test_slices_that_do_not_start_an_episode_are_refused(tmp_path):
    algo, batch, _ = sampled("podqn", tmp_path, num_envs=2)
    with pytest.raises(ValueError, match="episode start"):
        algo.make_loss(algo.make_actor())(batch[:, 1:])


FEED_FORWARD = ["dqn", "double_dqn", "dueling_dqn"]


def transitions(name: str, tmp_path, **config):
    """(algo, its loss, a sampled batch of 240 single transitions) with a target net
    unlike the online one."""
    algo, _, buffer = sampled(name, tmp_path, num_envs=6, **config)
    flat = buffer.storage[: len(buffer)]
    batch = flat[torch.randperm(len(flat), generator=torch.Generator().manual_seed(0))[:240]]
    loss = algo.make_loss(algo.make_actor())
    with torch.no_grad():
        loss.target_value_network_params.apply(lambda p: p.add_(0.1 * torch.randn_like(p)))
    return algo, loss, batch


@pytest.mark.parametrize("name", FEED_FORWARD)
@pytest.mark.parametrize("loss_function", ["l2", "smooth_l1"])
def test_feed_forward_losses_equal_torchrls_dqnloss(name, loss_function, tmp_path):
    """An independent implementation: TorchRL's DQNLoss with the same weights, per-UAV
    rewards and done flags at the agents' shape, gives the same loss."""
    from torchrl.objectives import DQNLoss

    algo, loss, batch = transitions(name, tmp_path, loss_function=loss_function)
    reference = DQNLoss(
        algo.make_actor(), delay_value=True, double_dqn=algo.double_dqn,
        loss_function=loss_function, action_space="categorical",
    )  # fmt: skip
    reference.set_keys(
        action=("agents", "action"), action_value=ACTION_VALUE,
        value=("agents", "chosen_action_value"), reward=("agents", "reward"),
        done=("agents", "done"), terminated=("agents", "terminated"),
    )  # fmt: skip
    reference.make_value_estimator(gamma=algo.config.gamma)
    reference.load_state_dict(loss.state_dict(), strict=False)
    flags = batch.clone()
    for key in ("done", "terminated"):
        flag = flags.get(("next", key))
        flags.set(("next", "agents", key), flag.unsqueeze(-2).expand(*flags.shape, 3, 1))
    torch.testing.assert_close(loss(batch)["loss"], reference(flags)["loss"])


class HalfwayDQN(DQN):
    """A new target rule through the hook alone: bootstrap from the mean of the max and
    the mean action value (a test algorithm, not in the registry)."""

    name = "halfway_dqn"

    def bootstrap_value(self, q_next_target, q_next_online):
        greedy = q_next_target.max(-1, keepdim=True).values
        return 0.5 * (greedy + q_next_target.mean(-1, keepdim=True))


def test_a_new_target_rule_changes_the_td_target_through_the_hook_alone(tmp_path):
    algo, loss, batch = transitions("dqn", tmp_path)
    halfway = HalfwayDQN(algo.config, UAVSearchEnv(num_envs=1, n_uavs=3, seed=0))
    new_loss = halfway.make_loss(algo.make_actor())
    new_loss.load_state_dict(loss.state_dict())
    with torch.no_grad():
        chosen, target = loss.td_terms(batch)
        new_chosen, new_target = new_loss.td_terms(batch)
        target_actor = copy_of(algo.make_actor(), loss.target_value_network_params)
        q_next = target_actor(batch["next"].clone()).get(ACTION_VALUE)
    torch.testing.assert_close(new_chosen, chosen)  # the same Q(o_t, a_t)
    alive = ~batch.get(("next", "terminated")).unsqueeze(-2)
    value = 0.5 * (q_next.max(-1, keepdim=True).values + q_next.mean(-1, keepdim=True))
    reward = batch.get(("next", "agents", "reward"))
    expected = (reward + algo.config.gamma * alive * value).squeeze(-1)
    torch.testing.assert_close(new_target, expected)
    assert not torch.allclose(new_target, target)
    assert math.isfinite(new_loss(batch)["loss"].item())
