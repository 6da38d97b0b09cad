"""DQN, Double DQN and Dueling DQN: shared feed-forward Q-networks, per-UAV rewards.

The paper's baselines. Each UAV learns independently from its own reward with one
network shared by all UAVs; they differ only in the target (max vs. online argmax)
and the head (plain vs. dueling).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from algos.base import Algorithm, LearnerConfig
from algos.networks import dueling_mlp_qnet, mlp_qnet
from conf.checks import Rule


@dataclass
class FeedForwardConfig(LearnerConfig):
    """DQN, Double DQN and Dueling DQN: a shared MLP on single transitions."""

    name: str = "dqn"
    hidden_sizes: list[int] = field(default_factory=lambda: [64, 64])
    """Hidden layer widths of the shared Q-network."""

    RULES: ClassVar[dict[str, Rule]] = {
        **LearnerConfig.RULES,
        "hidden_sizes": Rule("int_list", low=1),
    }


class DQN(Algorithm):
    """Target: max_a Q_target(o', a)."""

    name = "dqn"
    display_name = "DQN"
    colour = "#E69F00"
    config_class = FeedForwardConfig

    def make_network(self):
        return mlp_qnet(self.obs_dim, self.n_actions, list(self.config.hidden_sizes))


class DoubleDQN(DQN):
    """Target: Q_target(o', argmax_a Q_online(o', a))."""

    name = "double_dqn"
    display_name = "Double DQN"
    colour = "#56B4E9"
    double_dqn = True


class DuelingDQN(DQN):
    """Dueling head Q = V + A - mean(A) on a shared MLP; DQN target."""

    name = "dueling_dqn"
    display_name = "Dueling DQN"
    colour = "#009E73"

    def make_network(self):
        return dueling_mlp_qnet(self.obs_dim, self.n_actions, list(self.config.hidden_sizes))
