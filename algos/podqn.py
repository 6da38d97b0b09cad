"""PODQN, the paper's method (§4, Table 1, Eqs. 12, 18, 26).

Network, shared by all UAVs:
    obs -> Conv1d(1->4, k4, s2) -> ReLU -> Conv1d(4->1, k3, s1, p1)
        -> Linear 16 -> ReLU -> Linear 64 -> ReLU -> GRU 64 -> Linear 64 -> ReLU
        -> dueling head: V (1) + A (3) - mean(A)
Trained as a recurrent double DQN (online argmax, target value; Eq. 12) on each UAV's
own reward, with a soft target update tau = 0.05 (Eq. 26; set in conf/algo/podqn.yaml).
Table 1's shapes; no activation after the 1-channel conv2 (SPEC §7): a ReLU there left
its only channel dead from initialisation on some seeds, and with it a constant policy.
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import nn

from algos.base import Algorithm, RecurrentConfig
from algos.networks import Conv1dFeatures, DuelingHead, recurrent_qnet

CONV_TO_LINEAR = 16  # Table 1: out_features_1
LINEAR_TO_GRU = 64  # Table 1: out_features_2
GRU_TO_HEAD = 64  # Table 1: out_features_3


@dataclass
class PODQNConfig(RecurrentConfig):
    """PODQN's settings: the shared learner ones with Eq. 26's soft target update."""

    name: str = "podqn"
    target_update: str = "soft"
    tau: float = 0.05


class PODQN(Algorithm):
    name = "podqn"
    display_name = "PODQN"
    colour = "#D55E00"
    line_width = 2.4
    config_class = PODQNConfig
    recurrent = True
    double_dqn = True

    def make_network(self):
        features = Conv1dFeatures(self.obs_dim)
        pre = nn.Sequential(
            features,
            nn.Linear(features.out_features, CONV_TO_LINEAR),
            nn.ReLU(),
            nn.Linear(CONV_TO_LINEAR, LINEAR_TO_GRU),
            nn.ReLU(),
        )
        post = nn.Sequential(
            nn.Linear(self.config.rnn_hidden, GRU_TO_HEAD),
            nn.ReLU(),
            DuelingHead(GRU_TO_HEAD, self.n_actions),
        )
        return recurrent_qnet(pre, LINEAR_TO_GRU, self.config.rnn_hidden, post)
