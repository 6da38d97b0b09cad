"""DQN, Double DQN and Dueling DQN: shared feed-forward Q-networks, per-UAV rewards.

The paper's baselines. Each UAV learns independently from its own reward with one
network shared by all UAVs; they differ only in the target (max vs. online argmax)
and the head (plain vs. dueling).
"""

from __future__ import annotations

from algos.base import Algorithm
from algos.networks import dueling_mlp_qnet, mlp_qnet


class DQN(Algorithm):
    """Target: max_a Q_target(o', a)."""

    name = "dqn"

    def make_network(self):
        return mlp_qnet(self.obs_dim, self.n_actions, list(self.config.hidden_sizes))


class DoubleDQN(DQN):
    """Target: Q_target(o', argmax_a Q_online(o', a))."""

    name = "double_dqn"
    double_dqn = True


class DuelingDQN(DQN):
    """Dueling head Q = V + A - mean(A) on a shared MLP; DQN target."""

    name = "dueling_dqn"

    def make_network(self):
        return dueling_mlp_qnet(self.obs_dim, self.n_actions, list(self.config.hidden_sizes))
