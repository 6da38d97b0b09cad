"""TD losses: DQNLoss with a reward scale, and a recurrent TD loss over whole episodes.

Why the recurrent learners (PODQN, VDN, QMIX) do not use DQNLoss / QMixerLoss: those
evaluate o_{t+1} in a second pass over the batch's "next" tensordict, seeded with
("next", "agents", "rnn_hidden") -- which the online pass has just overwritten, and
which GRUModule in recurrent mode fills with zeros except at the last step. The target
network therefore ran o_1..o_T from a zero hidden state instead of the one it reaches
after o_0..o_t (TORCHRL_NOTES "Recurrent targets", SPEC §7). Neither loss can be given
its own next-step hidden states, so `RecurrentTDLoss` writes the few lines of the TD
loss by hand: stored slices are whole episodes from their start, so one pass of each
network over o_0..o_T gives every value the loss needs, each with the hidden state of
the stored episode. TorchRL still provides the rest: the functional parameters and
target copies (`convert_to_functional`, so `SoftUpdate` / `HardUpdate` work
unchanged), the mixers, recurrent mode, the distance functions.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch.nn import functional as F
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import DQNLoss, LossModule
from torchrl.objectives.utils import distance_loss

from algos.networks import ACTION_KEY, ACTION_VALUE_KEY, CHOSEN_VALUE_KEY, OBS_KEY


class TDAlgorithm(Protocol):
    """What these losses read of an algorithm (`algos.base.Algorithm` has it): declared
    here, so that this module needs nothing from algos.base, which builds the losses."""

    recurrent: bool
    double_dqn: bool
    team_reward: bool
    uses_state: bool


MASK_KEY = ("collector", "mask")
TEAM_VALUE_KEY = "chosen_action_value"


class ScaledDQNLoss(DQNLoss):
    """DQNLoss on rewards multiplied by `reward_scale` (SPEC §7: inside the loss only).

    The batch is shallow-copied before scaling, so the replay data (and every reported
    reward) stays in the env's units.
    """

    def __init__(self, *args, reward_scale: float = 1.0, **kwargs):
        super().__init__(*args, **kwargs)
        self.reward_scale = float(reward_scale)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        if self.reward_scale != 1.0:
            key = ("next", self.tensor_keys.reward)
            tensordict = tensordict.clone(False)
            tensordict.set(key, tensordict.get(key) * self.reward_scale)
        return super().forward(tensordict)


class RecurrentTDLoss(LossModule):
    """One-step TD loss of a recurrent Q-network over whole stored episodes.

    Per-UAV (no mixer): each UAV's own reward ("next", "agents", "reward"); the target is
    the double-DQN one (Eq. 12) when `double_dqn`, else the target network's max.
    Team (mixer): the team reward ("next", "reward"); the mixer sees Q_i(o_t, a_t) and
    the state at t, the target mixer max_a Q_target,i(o_{t+1}, a) and the state at t+1.
    `terminated` stops the bootstrap; a truncation at t_limit does not. Steps that
    ("collector", "mask") marks as padding contribute nothing.
    """

    value_network: TensorDictSequential
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams
    mixer_network: TensorDictModule
    mixer_network_params: TensorDictParams
    target_mixer_network_params: TensorDictParams

    def __init__(
        self,
        value_network: TensorDictSequential,
        mixer_network: TensorDictModule | None = None,
        *,
        gamma: float,
        double_dqn: bool = False,
        loss_function: str = "l2",
        reward_scale: float = 1.0,
    ):
        super().__init__()
        self.delay_value = True  # a target network, updated by SoftUpdate / HardUpdate
        self.double_dqn = double_dqn
        self.gamma = gamma
        self.loss_function = loss_function
        self.reward_scale = float(reward_scale)
        self.convert_to_functional(value_network, "value_network", create_target_params=True)
        self.has_mixer = mixer_network is not None
        if self.has_mixer:
            self.convert_to_functional(mixer_network, "mixer_network", create_target_params=True)

    @staticmethod
    def sequence(batch: TensorDictBase) -> TensorDictBase:
        """o_0..o_T `[B, T + 1]`: the first observation, then every next observation.

        Built from the next observations rather than by appending the last one: in a
        padded slice the episode's final o_{t+1} sits at the last real step, not at T.
        """
        obs = batch.get(OBS_KEY)
        is_init = batch.get("is_init")
        # The networks start from a zero hidden state at step 0: right only at an
        # episode start, which whole-episode slices (make_replay_buffer) guarantee.
        if not is_init[:, 0].all():
            raise ValueError("RecurrentTDLoss needs slices that start at an episode start")
        first = (slice(None), slice(0, 1))
        seq_obs = torch.cat([obs[first], batch.get(("next", *OBS_KEY))], dim=1)
        seq_init = torch.cat([is_init[first], batch.get(("next", "is_init"))], dim=1)
        lead = (batch.shape[0], batch.shape[1] + 1)
        return TensorDict({OBS_KEY: seq_obs, "is_init": seq_init}, batch_size=lead)

    def _action_values(self, params: TensorDictParams, seq: TensorDictBase) -> torch.Tensor:
        # No hidden state in `seq`: the GRU starts from zeros at o_0, the episode start.
        with params.to_module(self.value_network), set_recurrent_mode(True):
            return self.value_network(seq.clone(False)).get(ACTION_VALUE_KEY)

    def _mix(self, params: TensorDictParams, values: torch.Tensor, source) -> torch.Tensor:
        inputs = {k: source.get(k) for k in self.mixer_network.in_keys if k != CHOSEN_VALUE_KEY}
        td = TensorDict({CHOSEN_VALUE_KEY: values, **inputs}, batch_size=values.shape[:2])
        with params.to_module(self.mixer_network):
            return self.mixer_network(td).get(TEAM_VALUE_KEY)

    def td_terms(self, batch: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(Q(o_t, a_t), TD target, mask): `[B, T, n]` per UAV or `[B, T]` with a mixer."""
        seq = self.sequence(batch)
        q_online = self._action_values(self.value_network_params, seq)  # [B, T+1, n, A]
        action = batch.get(ACTION_KEY).unsqueeze(-1)  # [B, T, n, 1]
        chosen = q_online[:, :-1].gather(-1, action)
        with torch.no_grad():
            q_next = self._action_values(self.target_value_network_params, seq)[:, 1:]
            if self.double_dqn:  # Eq. 12: online argmax, from the same online pass
                next_value = q_next.gather(-1, q_online[:, 1:].argmax(-1, keepdim=True))
            else:
                next_value = q_next.max(-1, keepdim=True).values
        terminated = batch.get(("next", "terminated"))  # [B, T, 1]
        if self.has_mixer:
            chosen = self._mix(self.mixer_network_params, chosen, batch)  # [B, T, 1]
            with torch.no_grad():
                next_value = self._mix(self.target_mixer_network_params, next_value, batch["next"])
            reward = batch.get(("next", "reward"))
        else:
            reward = batch.get(("next", "agents", "reward"))  # [B, T, n, 1]
            terminated = terminated.unsqueeze(-2)
        bootstrap = (~terminated).to(next_value.dtype)
        target = reward * self.reward_scale + self.gamma * bootstrap * next_value
        mask = batch.get(MASK_KEY, None)
        if mask is None:
            mask = torch.ones(batch.shape, dtype=torch.bool, device=batch.device)
        return chosen.squeeze(-1), target.squeeze(-1), mask

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        chosen, target, mask = self.td_terms(tensordict)
        error = distance_loss(chosen, target, self.loss_function)
        mask = mask.reshape(*mask.shape, *(1,) * (error.ndim - mask.ndim)).expand_as(error)
        # Select, not multiply: padded steps may hold anything, and nan * 0 is nan.
        error = torch.where(mask, error, torch.zeros_like(error))
        return TensorDict(loss=error.sum() / mask.sum().clamp_min(1))


# -- the same TD loss on plain tensors ---------------------------------------------------
# For code that runs networks without TensorDict: the plain-PyTorch reference update
# (benchmarks.update_reference) and the vmapped update of seeds side by side
# (algos.stacked). Tests check it against the loss modules above on the same batch.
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
        mask = td.get(MASK_KEY, None)
        out["mask"] = torch.ones(td.shape, dtype=torch.bool) if mask is None else mask
    return out


def plain_td_loss(
    batch: Batch,
    algo: TDAlgorithm,
    config,
    q_online: Callable[[torch.Tensor], torch.Tensor],
    q_target: Callable[[torch.Tensor], torch.Tensor],
    mix_online: Callable | None = None,
    mix_target: Callable | None = None,
) -> torch.Tensor:
    """The learner's TD loss from plain tensors; `q_*` map observations to Q `[*, n, A]`,
    `mix_*(values, state)` per-UAV values `[*, n, 1]` to the team value `[*, 1]`.

    The passes a correct update needs: feed-forward, the online net at o_t and the target
    at o_{t+1} (Double DQN adds the online argmax at o_{t+1}); recurrent, one online and
    one target pass over o_0..o_T (the online argmax comes from the same online pass).
    """
    recurrent = algo.recurrent
    action = batch["action"].unsqueeze(-1)
    if recurrent:  # o_0..o_T: the first observation, then every next one
        obs = torch.cat([batch["obs"][:, :1], batch["next_obs"]], dim=1)
        q_all = q_online(obs)
        q, q_next_online = q_all[:, :-1], q_all[:, 1:]
    else:
        q = q_online(batch["obs"])
    chosen = q.gather(-1, action)
    with torch.no_grad():
        q_next = q_target(obs)[:, 1:] if recurrent else q_target(batch["next_obs"])
        if algo.double_dqn:
            if not recurrent:
                q_next_online = q_online(batch["next_obs"])
            next_value = q_next.gather(-1, q_next_online.argmax(-1, keepdim=True))
        else:
            next_value = q_next.max(-1, keepdim=True).values
    terminated = batch["terminated"]
    if mix_online is not None:
        chosen = mix_online(chosen, batch.get("state"))
        with torch.no_grad():
            next_value = mix_target(next_value, batch.get("next_state"))
    else:
        terminated = terminated.unsqueeze(-2)
    bootstrap = (~terminated).to(next_value.dtype)
    target = batch["reward"] * config.reward_scale + config.gamma * bootstrap * next_value
    distance = DISTANCES[config.loss_function]
    error = distance(chosen.squeeze(-1), target.squeeze(-1), reduction="none")
    if not recurrent:
        return error.mean()
    mask = batch["mask"].reshape(*batch["mask"].shape, *(1,) * (error.ndim - 2)).expand_as(error)
    return torch.where(mask, error, torch.zeros_like(error)).sum() / mask.sum().clamp_min(1)
