"""PODQN, the paper's method (§4, Table 1, Eqs. 12, 18, 26), and its ablations (SPEC §9).

Network, shared by all UAVs:
    obs -> Conv1d(1->4, k4, s2) -> ReLU -> Conv1d(4->1, k3, s1, p1)
        -> Linear 16 -> ReLU -> Linear 64 -> ReLU -> GRU 64 -> Linear 64 -> ReLU
        -> dueling head: V (1) + A (3) - mean(A)
Trained as a recurrent double DQN (online argmax, target value; Eq. 12) on each UAV's
own reward, with a soft target update tau = 0.05 (Eq. 26; set in conf/algo/podqn.yaml).
Table 1's shapes; no activation after the 1-channel conv2 (SPEC §7): a ReLU there left
its only channel dead from initialisation on some seeds, and with it a constant policy.

Ablations are fields of `PODQNConfig`, one component each, Table 1 by default:
- `front_end=linear`: one Linear from the observation to the conv stack's output width
  (then Linear 16 as before) instead of the Conv1d stack;
- `dueling=false`: one Linear to the 3 action values instead of the dueling head;
- `double=false`: bootstrap with the target net's max instead of Eq. 12;
- `recurrent=false`: the GRU replaced by Linear 64 -> ReLU. Without memory the network
  is a feed-forward Q-network, so it trains exactly as the DQN baselines do: on single
  transitions (32 * t_limit per batch, TorchRL's DQNLoss). Slices of whole episodes
  would give a feed-forward net the same TD targets, only correlated within a batch, and
  would need a second sequence loss for a net with no state to carry.
With every default the network is built exactly as before (same modules, same order of
parameter draws), so every committed PODQN result stands.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from tensordict.nn import TensorDictModule
from torch import nn

from algos.base import Algorithm, RecurrentConfig
from algos.networks import (
    ACTION_VALUE_KEY,
    OBS_KEY,
    Conv1dFeatures,
    DuelingHead,
    recurrent_qnet,
)
from conf.checks import Rule, one_of

CONV_TO_LINEAR = 16  # Table 1: out_features_1
LINEAR_TO_GRU = 64  # Table 1: out_features_2
GRU_TO_HEAD = 64  # Table 1: out_features_3
FRONT_ENDS = ("conv", "linear")
ABLATIONS: dict[str, object] = {
    "front_end": "linear",
    "dueling": False,
    "double": False,
    "recurrent": False,
}
"""Each single-component ablation of SPEC §9: the field and its non-Table-1 value."""


def ablation_overrides() -> tuple[str, ...]:
    """The Hydra override of each ablation, `algo.front_end=linear`, ... (`make ablate`)."""
    spelled = {True: "true", False: "false"}
    return tuple(f"algo.{field}={spelled.get(value, value)}" for field, value in ABLATIONS.items())


def ablation_labels() -> tuple[str, ...]:
    """Report labels of PODQN and its ablations: `podqn`, `podqn@algo.front_end=linear`, ...
    (the folders `conf.run_identity.folder_variant` gives those overrides)."""
    return ("podqn", *(f"podqn@{override}" for override in ablation_overrides()))


@dataclass
class PODQNConfig(RecurrentConfig):
    """PODQN's settings: the shared learner ones with Eq. 26's soft target update."""

    name: str = "podqn"
    target_update: str = "soft"
    tau: float = 0.05
    front_end: str = "conv"
    """Feature extractor: conv (Table 1's Conv1d stack) | linear (one Linear, same width)."""
    dueling: bool = True
    """Dueling head V + A - mean(A) (Eq. 18); false: one Linear to the action values."""
    double: bool = True
    """Double-DQN target (Eq. 12); false: the target network's max."""
    recurrent: bool = True
    """GRU memory; false: the GRU replaced by Linear(64, rnn_hidden) + ReLU, trained on transitions."""

    RULES: ClassVar[dict[str, Rule]] = {
        **RecurrentConfig.RULES,
        "front_end": one_of(*FRONT_ENDS),
        "dueling": one_of(True, False),
        "double": one_of(True, False),
        "recurrent": one_of(True, False),
    }


class PODQN(Algorithm):
    name = "podqn"
    display_name = "PODQN"
    colour = "#D55E00"
    line_width = 2.4
    config_class = PODQNConfig
    recurrent = True
    double_dqn = True

    def __init__(self, config: PODQNConfig, env):
        super().__init__(config, env)
        # Instance attributes over the class's Table 1 values: everything downstream (loss,
        # replay sampler, transforms, the stacked update) reads these.
        self.recurrent = config.recurrent
        self.double_dqn = config.double

    def _front_end(self) -> tuple[nn.Module, int]:
        """(feature extractor, its output width): Table 1's Conv1d stack, or one Linear
        from the observation to the same width."""
        if self.config.front_end == "conv":
            features = Conv1dFeatures(self.obs_dim)
            return features, features.out_features
        width = Conv1dFeatures.output_width(self.obs_dim)
        return nn.Linear(self.obs_dim, width), width

    def _head(self) -> nn.Module:
        if self.config.dueling:
            return DuelingHead(GRU_TO_HEAD, self.n_actions)
        return nn.Linear(GRU_TO_HEAD, self.n_actions)

    def make_network(self):
        front_end, width = self._front_end()
        pre = nn.Sequential(
            front_end,
            nn.Linear(width, CONV_TO_LINEAR),
            nn.ReLU(),
            nn.Linear(CONV_TO_LINEAR, LINEAR_TO_GRU),
            nn.ReLU(),
        )
        hidden = self.config.rnn_hidden
        # Without memory, the GRU's place goes to a Linear of the same width, then ReLU.
        stateless = None if self.recurrent else (nn.Linear(LINEAR_TO_GRU, hidden), nn.ReLU())
        post = nn.Sequential(nn.Linear(hidden, GRU_TO_HEAD), nn.ReLU(), self._head())
        if stateless is None:  # the GRU is built last, as Table 1's network always was
            return recurrent_qnet(pre, LINEAR_TO_GRU, hidden, post)
        net = nn.Sequential(*pre, *stateless, *post)  # one module: a feed-forward Q-network
        return TensorDictModule(net, in_keys=[OBS_KEY], out_keys=[ACTION_VALUE_KEY])
