"""The algorithm interface: one network hook, TorchRL pieces for everything else.

An algorithm says which network maps observations to per-UAV action values
(`make_network`) and, where it differs from independent per-UAV DQN, which loss trains
it (`make_loss`). The training loop (`algos.trainer`) does the rest identically for
every algorithm, so comparisons differ only where the algorithms do.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.data import Composite, Unbounded
from torchrl.envs import EnvBase, InitTracker, TensorDictPrimer, Transform
from torchrl.modules import EGreedyModule, QValueModule
from torchrl.objectives import HardUpdate, LossModule, SoftUpdate

from algos.networks import ACTION_VALUE_KEY, HIDDEN_KEY, OBS_KEY

ACTION_KEY = ("agents", "action")
CHOSEN_VALUE_KEY = ("agents", "chosen_action_value")
TARGET_UPDATES = ("hard", "soft")
LOSS_FUNCTIONS = ("l2", "smooth_l1", "l1")


@dataclass
class AlgoConfig:
    """Hyperparameters of one algorithm; the paper's Table 1 values by default."""

    name: str = "podqn"
    """Registry name: random | dqn | double_dqn | dueling_dqn | vdn | qmix | podqn."""
    lr: float = 1e-4
    """Adam learning rate (Table 1)."""
    gamma: float = 0.99
    """Discount factor."""
    grad_clip: float = 10.0
    """Gradient-norm clipping threshold."""
    batch_episodes: int = 32
    """Batch size in episodes (Table 1): 32 slices of t_limit steps, or 32*t_limit transitions."""
    buffer_episodes: int = 3000
    """Replay capacity in episodes (Table 1): the buffer holds buffer_episodes*t_limit frames."""
    eps_init: float = 1.0
    """Initial epsilon of epsilon-greedy exploration."""
    eps_min: float = 0.05
    """Final epsilon; the annealing length is budget.eps_anneal_frames."""
    target_update: str = "hard"
    """Target-network update rule: hard (copy every hard_update_interval updates) | soft."""
    tau: float = 0.05
    """Soft-update factor (Eq. 26), used when target_update=soft."""
    hard_update_interval: int = 200
    """Gradient updates between target-network copies, used when target_update=hard."""
    hidden_sizes: list[int] = field(default_factory=lambda: [64, 64])
    """Hidden layer widths of the feed-forward Q-networks."""
    rnn_hidden: int = 64
    """GRU hidden size of the recurrent agents."""
    mixing_embed: int = 32
    """QMIX mixing-network embedding size."""
    loss_function: str = "l2"
    """TD-error loss: l2 | smooth_l1 | l1."""
    reward_scale: float = 1.0
    """Multiplies rewards inside the loss only; reported rewards stay in env units."""

    def validate(self) -> None:
        if self.target_update not in TARGET_UPDATES:
            raise ValueError(
                f"algo.target_update must be one of {TARGET_UPDATES}, got {self.target_update!r}"
            )
        if self.loss_function not in LOSS_FUNCTIONS:
            raise ValueError(
                f"algo.loss_function must be one of {LOSS_FUNCTIONS}, got {self.loss_function!r}"
            )
        for key in ("lr", "grad_clip", "batch_episodes", "buffer_episodes", "rnn_hidden"):
            if getattr(self, key) <= 0:
                raise ValueError(f"algo.{key} must be > 0, got {getattr(self, key)!r}")
        if not (math.isfinite(self.reward_scale) and self.reward_scale > 0):
            raise ValueError(f"algo.reward_scale must be finite and > 0, got {self.reward_scale!r}")
        if not 0 < self.tau <= 1:
            raise ValueError(f"algo.tau must be in (0, 1], got {self.tau!r}")
        if not 0 <= self.gamma <= 1:
            raise ValueError(f"algo.gamma must be in [0, 1], got {self.gamma!r}")


class Algorithm(ABC):
    """Base class; subclasses implement `make_network` and may override `make_loss`."""

    name: ClassVar[str]
    recurrent: ClassVar[bool] = False
    """Trains on episode slices with a GRU hidden state (else on single transitions)."""
    team_reward: ClassVar[bool] = False
    """Learns from the team reward (mixers) rather than each UAV's own reward."""
    learns: ClassVar[bool] = True
    double_dqn: ClassVar[bool] = False
    """Bootstrap with the online argmax evaluated by the target net (Eq. 12)."""
    uses_state: ClassVar[bool] = False
    """Its loss reads the global "state" (QMIX's mixer); agents never do."""

    def __init__(self, config: AlgoConfig, env: EnvBase):
        config.validate()
        self.config = config
        self.action_spec = env.full_action_spec_unbatched
        self.n_agents = env.n_uavs
        self.obs_dim = env.obs_dim
        self.n_actions = self.action_spec[ACTION_KEY].space.n
        self.state_dim = env.observation_spec["state"].shape[-1]

    # -- the hook ----------------------------------------------------------------------
    @abstractmethod
    def make_network(self) -> TensorDictModuleBase:
        """Module writing ("agents", "action_value") `[*, n, n_actions]` from observations."""

    # -- defaults every algorithm shares -----------------------------------------------
    def make_actor(self) -> TensorDictSequential:
        """Greedy actor: network then argmax (TorchRL's QValueModule)."""
        return TensorDictSequential(
            self.make_network(),
            QValueModule(
                action_value_key=ACTION_VALUE_KEY,
                out_keys=[ACTION_KEY, ACTION_VALUE_KEY, CHOSEN_VALUE_KEY],
                spec=self.action_spec,
                action_space="categorical",
            ),
        )

    def make_exploration(self) -> EGreedyModule:
        return EGreedyModule(
            spec=self.action_spec,
            eps_init=self.config.eps_init,
            eps_end=self.config.eps_min,
            action_key=ACTION_KEY,
        )

    def make_loss(self, actor: TensorDictSequential) -> LossModule:
        """Independent per-UAV TD loss with the UAV's own reward (DQN family, PODQN).

        Recurrent agents get `RecurrentTDLoss`: DQNLoss would bootstrap from a zeroed
        hidden state (algos/losses.py says why).
        """
        from algos.losses import RecurrentTDLoss, ScaledDQNLoss  # they import this module

        if self.recurrent:
            return RecurrentTDLoss(
                actor,
                gamma=self.config.gamma,
                double_dqn=self.double_dqn,
                loss_function=self.config.loss_function,
                reward_scale=self.config.reward_scale,
            )
        loss = ScaledDQNLoss(
            actor,
            reward_scale=self.config.reward_scale,
            delay_value=True,
            double_dqn=self.double_dqn,
            loss_function=self.config.loss_function,
            action_space="categorical",
        )
        loss.set_keys(
            action=ACTION_KEY,
            action_value=ACTION_VALUE_KEY,
            value=CHOSEN_VALUE_KEY,
            reward=("agents", "reward"),
            done=("agents", "done"),
            terminated=("agents", "terminated"),
        )
        loss.make_value_estimator(gamma=self.config.gamma)
        return loss

    def make_target_updater(self, loss: LossModule) -> SoftUpdate | HardUpdate:
        if self.config.target_update == "soft":
            return SoftUpdate(loss, tau=self.config.tau)
        return HardUpdate(loss, value_network_update_interval=self.config.hard_update_interval)

    def env_transforms(self) -> list[Transform]:
        """Transforms the env needs for this policy: episode-start flags and GRU state."""
        if not self.recurrent:
            return []
        hidden = Unbounded((self.n_agents, 1, self.config.rnn_hidden))
        primer = TensorDictPrimer(
            Composite({"agents": Composite({HIDDEN_KEY[-1]: hidden}, shape=(self.n_agents,))}),
            expand_specs=True,
        )
        return [InitTracker(), primer]

    def replay_keys(self) -> list:
        """What the replay buffer stores: only what this algorithm's loss reads."""
        keys = [OBS_KEY, ACTION_KEY, "done", "terminated", ("collector", "traj_ids")]
        keys += [("next", *OBS_KEY), ("next", "agents", "reward"), ("next", "reward")]
        keys += [("next", "done"), ("next", "terminated"), ("next", "truncated")]
        if self.recurrent:
            # No hidden state: slices start at the episode start (is_init, hidden zero),
            # and the loss reruns both networks from there over o_0..o_T.
            keys += ["is_init", ("next", "is_init")]
        if self.uses_state:
            keys += ["state", ("next", "state")]
        return keys

    def prepare_batch(self, batch: TensorDictBase) -> TensorDictBase:
        """DQNLoss with per-agent rewards needs the done flags at the agents' shape [*, n, 1]."""
        if self.team_reward or self.recurrent:
            return batch
        lead = batch.shape
        for key in ("done", "terminated"):
            flag = batch.get(("next", key))
            batch.set(("next", "agents", key), flag.unsqueeze(-2).expand(*lead, self.n_agents, 1))
        return batch
