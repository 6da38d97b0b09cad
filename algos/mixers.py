"""VDN and QMIX: recurrent agents trained on the team reward through a mixer.

The agent is PyMARL's RNN agent (Linear -> ReLU -> GRU -> Linear), shared by all UAVs.
The mixer turns the chosen per-UAV values into one team value: a sum (VDN) or a
monotonic hypernetwork of the global "state" (QMIX, TorchRL's `QMixer`).
"""

from __future__ import annotations

from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import QMixer, VDNMixer
from torchrl.objectives import LossModule

from algos.base import CHOSEN_VALUE_KEY, Algorithm
from algos.losses import TEAM_VALUE_KEY, RecurrentTDLoss
from algos.networks import recurrent_qnet


class _MixedRecurrent(Algorithm):
    recurrent = True
    team_reward = True

    def make_network(self):
        hidden = self.config.rnn_hidden
        pre = nn.Sequential(nn.Linear(self.obs_dim, hidden), nn.ReLU())
        return recurrent_qnet(pre, hidden, hidden, nn.Linear(hidden, self.n_actions))

    def make_mixer(self) -> nn.Module:
        raise NotImplementedError

    def mixer_in_keys(self) -> list:
        return [CHOSEN_VALUE_KEY]

    def make_loss(self, actor) -> LossModule:
        """The team TD loss through the mixer (not QMixerLoss: algos/losses.py says why)."""
        mixer = TensorDictModule(
            self.make_mixer(), in_keys=self.mixer_in_keys(), out_keys=[TEAM_VALUE_KEY]
        )
        return RecurrentTDLoss(
            actor,
            mixer,
            gamma=self.config.gamma,
            loss_function=self.config.loss_function,
            reward_scale=self.config.reward_scale,
        )


class VDN(_MixedRecurrent):
    """Q_team = sum_i Q_i."""

    name = "vdn"

    def make_mixer(self):
        return VDNMixer(n_agents=self.n_agents, device="cpu")


class QMIX(_MixedRecurrent):
    """Q_team = monotonic mix of the Q_i, weights from hypernetworks of "state"."""

    name = "qmix"
    uses_state = True

    def make_mixer(self):
        return QMixer(
            state_shape=(self.state_dim,),
            mixing_embed_dim=self.config.mixing_embed,
            n_agents=self.n_agents,
            device="cpu",
        )

    def mixer_in_keys(self):
        return [CHOSEN_VALUE_KEY, "state"]
