"""The TD loss, written once, for every learner and every run (SPEC §7).

Three pieces, each used by every run, one seed or many side by side:

- `batch_tensors`: the plain tensors a TD update reads, from a replay sample;
- `QFunction`: an algorithm's Q-network as a function of plain observation tensors, run
  with whatever parameters are swapped in (a seed's slice under `torch.vmap`, or the
  target network's);
- `td_terms` / `td_loss`: Q(o_t, a_t), the TD target and the loss. The recurrent
  learners see whole stored episodes: one pass of each network over o_0..o_T gives
  every value the loss needs, each with the hidden state of the stored episode. The
  value of o_{t+1} comes from the algorithm's one target-rule hook,
  `Algorithm.bootstrap_value` (max, or Eq. 12's online argmax).

`TDParams` holds a learner's parameters and their target copies the TorchRL way
(`convert_to_functional`, so `SoftUpdate` / `HardUpdate` work unchanged); its
`forward` is the same `td_loss`. `algos.training.stacked.StackedUpdate` trains them.

Why not TorchRL's DQNLoss / QMixerLoss: those evaluate o_{t+1} in a second pass seeded
with ("next", "agents", "rnn_hidden"), which the online pass has just overwritten and
which GRUModule in recurrent mode fills with zeros except at the last step, so the
target network ran o_1..o_T from a zero hidden state (TORCHRL_NOTES "Recurrent
targets"). And `nn.GRU` has no vmap batching rule, so neither runs seeds side by side.
DQNLoss still checks this module: the feed-forward losses equal its value
(tests/test_losses.py).
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable
from typing import Protocol

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torch.nn import functional as F
from torchrl.objectives import LossModule

from algos.networks import (
    ACTION_KEY,
    ACTION_VALUE_KEY,
    OBS_KEY,
    Conv1dFeatures,
    RecurrentQNet,
)


class TDAlgorithm(Protocol):
    """What the TD loss reads of an algorithm (`algos.base.Algorithm` has it): declared
    here, so that this module needs nothing from algos.base, which builds the loss."""

    recurrent: bool
    team_reward: bool
    uses_state: bool

    def bootstrap_value(
        self, q_next_target: torch.Tensor, q_next_online: Callable[[], torch.Tensor]
    ) -> torch.Tensor: ...


MASK_KEY = ("collector", "mask")
TEAM_VALUE_KEY = "chosen_action_value"
Batch = dict[str, torch.Tensor]
DISTANCES = {"l2": F.mse_loss, "smooth_l1": F.smooth_l1_loss, "l1": F.l1_loss}


def batch_tensors(td: TensorDictBase, algo: TDAlgorithm) -> Batch:
    """The plain tensors a TD update reads, from a replay TensorDict (a sample or storage)."""
    out = {
        "obs": td.get(OBS_KEY),
        "next_obs": td.get(("next", *OBS_KEY)),
        "action": td.get(ACTION_KEY),
        "terminated": td.get(("next", "terminated")),
        "reward": td.get(("next", "reward") if algo.team_reward else ("next", "agents", "reward")),
    }
    if algo.uses_state:
        out["state"], out["next_state"] = td.get("state"), td.get(("next", "state"))
    if algo.recurrent:
        # The networks start from a zero hidden state at o_0: right only at an episode
        # start, which whole-episode slices (components.make_replay_buffer) guarantee.
        is_init = td.get("is_init", None)
        if is_init is not None and td.ndim == 2 and not is_init[:, 0].all():
            raise ValueError("the recurrent TD loss needs slices that start at an episode start")
        mask = td.get(MASK_KEY, None)
        out["mask"] = (
            torch.ones(td.shape, dtype=torch.bool, device=td.device) if mask is None else mask
        )
    return out


def gru_sequence(x: torch.Tensor, gru: nn.GRU) -> torch.Tensor:
    """`nn.GRU`'s output `[N, T, H]` for inputs `[N, T, E]` from h_0 = 0, one op per gate.

    Reads the GRU's parameters as attributes, so it runs with whatever `to_module` put
    there (a seed's slice under vmap; `nn.GRU` itself has no vmap rule). Gates in
    nn.GRU's order (reset, update, new).
    """
    gates_x = F.linear(x, gru.weight_ih_l0, gru.bias_ih_l0)  # every step's input part at once
    hidden = x.new_zeros(x.shape[0], gru.hidden_size)
    outputs = []
    for gate_x in gates_x.unbind(1):  # unbind: one backward for all steps, not T slices
        gate_h = F.linear(hidden, gru.weight_hh_l0, gru.bias_hh_l0)
        reset_x, update_x, new_x = gate_x.chunk(3, -1)
        reset_h, update_h, new_h = gate_h.chunk(3, -1)
        reset = torch.sigmoid(reset_x + reset_h)
        update = torch.sigmoid(update_x + update_h)
        new = torch.tanh(new_x + reset * new_h)
        hidden = new + update * (hidden - new)
        outputs.append(hidden)
    return torch.stack(outputs, 1)


def q_network(actor: nn.Module) -> TensorDictModule | RecurrentQNet:
    """The Q-network inside an actor (network, then QValueModule): the recurrent one, or
    the feed-forward module that maps observations to action values."""
    for module in actor.modules():
        if isinstance(module, RecurrentQNet):
            return module
    for module in actor.modules():
        if isinstance(module, TensorDictModule) and list(module.out_keys) == [ACTION_VALUE_KEY]:
            return module
    raise TypeError(f"no Q-network (a module writing {ACTION_VALUE_KEY}) in {type(actor).__name__}")


class QFunction:
    """A copy of an actor's Q-network as `q(params, obs) -> Q` on plain tensors.

    `params` is laid out as `TensorDict.from_module(actor)`. Every module sees 2-D
    inputs `[rows, features]`: under vmap a matmul of a 2-D input with per-seed weights
    is one batched matmul, while a `[B, T, n, features]` input broadcasts the weights
    over B * T (a copy each) into thousands of tiny matmuls.
    """

    def __init__(self, actor: nn.Module, vmapped: bool = False):
        self.actor = copy.deepcopy(actor)  # the seeds' own actors are never touched
        self.network = q_network(self.actor)
        self.recurrent = isinstance(self.network, RecurrentQNet)
        self.vmapped = vmapped

    @property
    def vmapped(self) -> bool:
        """Whether it runs under `torch.vmap`: then the GRU runs gate by gate
        (`gru_sequence`; `nn.GRU` has no vmap rule) and the Conv1d front end as matmuls (a
        batched matmul, where a convolution with per-seed weights becomes a slow grouped
        one). Otherwise `nn.GRU` (one fused op: faster for one seed, README "Seeds side by
        side") and the convolutions as they are."""
        return self._vmapped

    @vmapped.setter
    def vmapped(self, value: bool) -> None:
        self._vmapped = bool(value)
        for module in self.actor.modules():
            if isinstance(module, Conv1dFeatures):
                module.as_matmul = self._vmapped

    def __call__(self, params: TensorDictBase, obs: torch.Tensor) -> torch.Tensor:
        with params.to_module(self.actor):
            if not self.recurrent:
                values = self.network.module(obs.reshape(-1, obs.shape[-1]))
                return values.reshape(*obs.shape[:-1], -1)
            net = self.network
            b, steps, n, obs_dim = obs.shape  # every UAV its own sequence
            embedding = net.pre(obs.transpose(1, 2).reshape(b * n * steps, obs_dim))
            sequences = embedding.reshape(b * n, steps, -1)
            # (nn.GRU: batch_first, h_0 = 0, as gru_sequence)
            fused = not self.vmapped
            memory = net.gru(sequences)[0] if fused else gru_sequence(sequences, net.gru)
            values = net.post(memory.reshape(b * n * steps, -1))
            return values.reshape(b, n, steps, -1).transpose(1, 2)


Q = Callable[[torch.Tensor], torch.Tensor]
Mix = Callable[[torch.Tensor, torch.Tensor | None], torch.Tensor]


def td_terms(
    batch: Batch,
    algo: TDAlgorithm,
    config,
    q_online: Q,
    q_target: Q,
    mix_online: Mix | None = None,
    mix_target: Mix | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(Q(o_t, a_t), TD target): `[B, n]` / `[B, T, n]` per UAV, `[B]` / `[B, T]` mixed.

    `q_*` map observations to Q `[*, n, A]`; `mix_*(values, state)` per-UAV values
    `[*, n, 1]` to the team value `[*, 1]`. The passes a correct update needs:
    feed-forward, the online net at o_t and the target at o_{t+1} (plus the online net
    at o_{t+1} if the target rule asks for it); recurrent, one online and one target
    pass over o_0..o_T (the online values at o_{t+1} come from the same online pass).
    `terminated` stops the bootstrap; a truncation at t_limit does not.
    """
    action = batch["action"].unsqueeze(-1)
    if algo.recurrent:  # o_0..o_T: the first observation, then every next one
        # Built from the next observations rather than by appending the last one: in a
        # padded slice the episode's final o_{t+1} sits at the last real step, not at T.
        obs = torch.cat([batch["obs"][:, :1], batch["next_obs"]], dim=1)
        q_all = q_online(obs)
        q = q_all[:, :-1]
        q_next_online = lambda: q_all[:, 1:].detach()  # noqa: E731
    else:
        q = q_online(batch["obs"])
        q_next_online = lambda: q_online(batch["next_obs"])  # noqa: E731
    chosen = q.gather(-1, action)
    with torch.no_grad():
        q_next = q_target(obs)[:, 1:] if algo.recurrent else q_target(batch["next_obs"])
        next_value = algo.bootstrap_value(q_next, q_next_online)
    terminated = batch["terminated"]
    if mix_online is not None:
        chosen = mix_online(chosen, batch.get("state"))
        with torch.no_grad():
            next_value = mix_target(next_value, batch.get("next_state"))
    else:
        terminated = terminated.unsqueeze(-2)
    bootstrap = (~terminated).to(next_value.dtype)
    target = batch["reward"] * config.reward_scale + config.gamma * bootstrap * next_value
    return chosen.squeeze(-1), target.squeeze(-1)


def td_loss(batch: Batch, algo: TDAlgorithm, config, *functions, **mixers) -> torch.Tensor:
    """The learner's TD loss (`td_terms`' arguments); steps that the batch's mask marks
    as padding contribute nothing."""
    chosen, target = td_terms(batch, algo, config, *functions, **mixers)
    error = DISTANCES[config.loss_function](chosen, target, reduction="none")
    if not algo.recurrent:
        return error.mean()
    mask = batch["mask"].reshape(*batch["mask"].shape, *(1,) * (error.ndim - 2)).expand_as(error)
    # Select, not multiply: padded steps may hold anything, and nan * 0 is nan.
    return torch.where(mask, error, torch.zeros_like(error)).sum() / mask.sum().clamp_min(1)


class Mixer:
    """A mixer network as `mix(params, values, state) -> team value` on plain tensors."""

    def __init__(self, mixer_network: TensorDictModule):
        self.module = copy.deepcopy(mixer_network).module
        self.reads_state = "state" in mixer_network.in_keys

    def __call__(self, params: TensorDictBase, values: torch.Tensor, state) -> torch.Tensor:
        if not self.reads_state:  # VDN's sum has no parameters
            return self.module(values)
        with params.get("module").to_module(self.module):
            return self.module(values, state)


class TDParams(LossModule):
    """A learner's parameters: the actor's (value network) and the mixer's, online and
    target, as TorchRL functional parameters. `forward` is `td_loss` on a replay sample.
    """

    value_network: TensorDictSequential
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams
    mixer_network: TensorDictModule
    mixer_network_params: TensorDictParams
    target_mixer_network_params: TensorDictParams

    def __init__(self, actor: TensorDictSequential, algo: TDAlgorithm, config,
                 mixer_network: TensorDictModule | None = None):  # fmt: skip
        super().__init__()
        self.delay_value = True  # a target network, updated by SoftUpdate / HardUpdate
        self.algo, self.config = algo, config
        self.convert_to_functional(actor, "value_network", create_target_params=True)
        self.has_mixer = mixer_network is not None
        if self.has_mixer:
            self.convert_to_functional(mixer_network, "mixer_network", create_target_params=True)

    def loss_functions(self) -> tuple[QFunction, Mixer | None]:
        """New copies of the networks as the plain-tensor Q-function and mixer the TD
        update runs these parameters in (each `StackedUpdate` configures its own)."""
        return QFunction(self.value_network), Mixer(self.mixer_network) if self.has_mixer else None

    @functools.cached_property
    def _functions(self) -> tuple[QFunction, Mixer | None]:
        """This module's own copies for `forward` / `td_terms`: made on first use, once."""
        return self.loss_functions()

    def _arguments(self, tensordict: TensorDictBase) -> tuple:
        """`td_terms` / `td_loss` arguments for a replay sample with these parameters."""
        q, mixer = self._functions
        online, target = self.value_network_params, self.target_value_network_params
        functions = (lambda o: q(online, o), lambda o: q(target, o))
        mixers = {}
        if mixer is not None:
            mixers = {
                "mix_online": lambda v, s: mixer(self.mixer_network_params, v, s),
                "mix_target": lambda v, s: mixer(self.target_mixer_network_params, v, s),
            }
        return batch_tensors(tensordict, self.algo), self.algo, self.config, *functions, mixers

    def td_terms(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """(Q(o_t, a_t), TD target) on a replay sample (`algos.losses.td_terms`)."""
        *arguments, mixers = self._arguments(tensordict)
        return td_terms(*arguments, **mixers)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        *arguments, mixers = self._arguments(tensordict)
        return TensorDict(loss=td_loss(*arguments, **mixers))
