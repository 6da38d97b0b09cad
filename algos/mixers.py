"""VDN and QMIX: recurrent agents trained on the team reward through a mixer.

The agent is PyMARL's RNN agent (Linear -> ReLU -> GRU -> Linear), shared by all UAVs.
The mixer turns the chosen per-UAV values into one team value: a sum (VDN) or a
monotonic hypernetwork of the global "state" (QMIX, TorchRL's `QMixer`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from torch import nn
from torchrl.modules import QMixer, VDNMixer

from algos.base import Algorithm, RecurrentConfig
from algos.networks import recurrent_qnet
from conf.checks import Rule, positive_int


@dataclass
class QMixConfig(RecurrentConfig):
    """QMIX: a recurrent agent plus the mixer's embedding size."""

    name: str = "qmix"
    mixing_embed: int = 32
    """QMIX mixing-network embedding size."""

    RULES: ClassVar[dict[str, Rule]] = {**RecurrentConfig.RULES, "mixing_embed": positive_int()}


class _MixedRecurrent(Algorithm):
    config_class = RecurrentConfig
    recurrent = True
    team_reward = True

    def make_network(self):
        hidden = self.config.rnn_hidden
        pre = nn.Sequential(nn.Linear(self.obs_dim, hidden), nn.ReLU())
        return recurrent_qnet(pre, hidden, hidden, nn.Linear(hidden, self.n_actions))

    def make_mixer(self) -> nn.Module:
        raise NotImplementedError


class VDN(_MixedRecurrent):
    """Q_team = sum_i Q_i."""

    name = "vdn"
    display_name = "VDN"
    colour = "#CC79A7"

    def make_mixer(self):
        return VDNMixer(n_agents=self.n_agents, device="cpu")


class QMIX(_MixedRecurrent):
    """Q_team = monotonic mix of the Q_i, weights from hypernetworks of "state"."""

    name = "qmix"
    display_name = "QMIX"
    colour = "#0072B2"
    config_class = QMixConfig
    uses_state = True

    def make_mixer(self):
        return QMixer(
            state_shape=(self.state_dim,),
            mixing_embed_dim=self.config.mixing_embed,
            n_agents=self.n_agents,
            device="cpu",
        )
