"""The algorithm interface: one network hook, TorchRL pieces for everything else.

An algorithm says which network maps observations to per-UAV action values
(`make_network`) and, where it differs from independent per-UAV DQN, how the TD target
values the next observation (`bootstrap_value`, the target rule) and which mixer turns
the UAVs' values into the team's (`make_mixer`). The TD loss (`algos.losses`), the update
(`algos.training.stacked`) and the training loop (`algos.training.trainer`) do the rest identically for
every algorithm, so comparisons differ only where the algorithms do.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import EnvBase, InitTracker, TensorDictPrimer, Transform
from torchrl.modules import EGreedyModule, QValueModule
from torchrl.objectives import HardUpdate, SoftUpdate

from algos.losses import TEAM_VALUE_KEY, TDParams
from algos.networks import ACTION_KEY, ACTION_VALUE_KEY, CHOSEN_VALUE_KEY, HIDDEN_KEY, OBS_KEY
from conf.algo_base import AlgoConfig  # re-exported: every algorithm config's root
from conf.checks import (
    ConfigValueError,
    Rule,
    nonnegative_float,
    one_of,
    positive_float,
    positive_int,
    unit_interval,
)

TARGET_UPDATES = ("hard", "soft")
LOSS_FUNCTIONS = ("l2", "smooth_l1", "l1")


@dataclass
class LearnerConfig(AlgoConfig):
    """Hyperparameters every learner shares; the paper's Table 1 values by default."""

    UPDATE_NOT_COMPILED: ClassVar[str] = ""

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
    """Final epsilon (<= eps_init); the annealing length is budget.eps_anneal_frames."""
    target_update: str = "hard"
    """Target-network update rule: hard (copy every hard_update_interval updates) | soft."""
    tau: float = 0.05
    """Soft-update factor (Eq. 26), used when target_update=soft."""
    hard_update_interval: int = 200
    """Gradient updates between target-network copies, used when target_update=hard."""
    loss_function: str = "l2"
    """TD-error loss: l2 | smooth_l1 | l1."""
    reward_scale: float = 1.0
    """Multiplies rewards inside the loss only; reported rewards stay in env units."""
    updates_per_episode: float = 0.5
    """Gradient updates per collected episode (the update-to-data ratio; tuned per learner)."""

    RULES: ClassVar[dict[str, Rule]] = {
        **AlgoConfig.RULES,
        "lr": positive_float(),
        "gamma": unit_interval(),
        "grad_clip": positive_float(),
        "batch_episodes": positive_int(),
        "buffer_episodes": positive_int(),
        "eps_init": unit_interval(),
        "eps_min": unit_interval(),
        "target_update": one_of(*TARGET_UPDATES),
        "tau": unit_interval(open_low=True),
        "hard_update_interval": positive_int(),
        "loss_function": one_of(*LOSS_FUNCTIONS),
        "reward_scale": positive_float(),
        "updates_per_episode": nonnegative_float(),
    }

    def validate(self) -> None:
        super().validate()
        if self.eps_min > self.eps_init:
            raise ConfigValueError(
                f"algo.eps_min must be <= algo.eps_init (epsilon only decreases), got "
                f"eps_min={self.eps_min!r} > eps_init={self.eps_init!r}"
            )


@dataclass
class RecurrentConfig(LearnerConfig):
    """Learners with a GRU agent (trained on whole stored episodes)."""

    rnn_hidden: int = 64
    """GRU hidden size of the recurrent agents."""

    RULES: ClassVar[dict[str, Rule]] = {**LearnerConfig.RULES, "rnn_hidden": positive_int()}
    # Dynamo breaks the recurrent loss's graph before its first op (a TensorDict
    # isinstance it cannot resolve) and runs it eagerly: compiling would change nothing.
    UPDATE_NOT_COMPILED: ClassVar[str] = "is recurrent (dynamo runs its loss eagerly)"


class Algorithm(ABC):
    """Base class; subclasses implement `make_network` and may override `bootstrap_value`
    (the TD target rule) and `make_mixer` (a team value)."""

    name: ClassVar[str]
    """Registry key: the `algo=` choice, the run-folder name, the table column id."""
    display_name: ClassVar[str]
    """Name in tables and figure legends."""
    colour: ClassVar[str] = "#7F7F7F"
    """Line colour in figures (non-learning entries are drawn dashed)."""
    line_width: ClassVar[float] = 1.7
    """Line width in figures (the paper's proposed method is drawn thicker)."""
    config_class: ClassVar[type[AlgoConfig]] = LearnerConfig
    """Its typed config: an override that is not one of its fields fails, naming the key."""
    reference: ClassVar[bool] = False
    """A reference policy of SPEC §6 (no learning; the top of the normalised score)."""
    ceiling: ClassVar[bool] = False
    """Reads the episode's true targets (SPEC §9 oracle): the ceiling row of every table,
    drawn dotted, never the top of the normalised score."""
    recurrent: ClassVar[bool] = False
    """Trains on episode slices with a GRU hidden state (else on single transitions)."""
    team_reward: ClassVar[bool] = False
    """Learns from the team reward (mixers) rather than each UAV's own reward."""
    learns: ClassVar[bool] = True
    on_policy: ClassVar[bool] = False
    """Learns from each freshly collected batch (PPO: `algos.training.on_policy`) instead
    of a replay buffer; `algos.training.trainer` picks the loop by it."""
    double_dqn: ClassVar[bool] = False
    """Bootstrap with the online argmax evaluated by the target net (Eq. 12): what the
    default `bootstrap_value` reads."""
    uses_state: ClassVar[bool] = False
    """Its loss reads the global "state" (QMIX's mixer); agents never do."""

    def __init__(self, config: AlgoConfig, env: EnvBase):
        if not isinstance(config, self.config_class):
            raise TypeError(
                f"algo {self.name!r} takes a {self.config_class.__name__}, "
                f"got {type(config).__name__}"
            )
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

    def bootstrap_value(
        self, q_next_target: torch.Tensor, q_next_online: Callable[[], torch.Tensor]
    ) -> torch.Tensor:
        """The target rule: each UAV's value of o_{t+1} `[*, n, 1]`, from the target net's
        Q `[*, n, A]` there and (called only if needed) the online net's.

        Eq. 12's double DQN (the online argmax, valued by the target net) when
        `double_dqn`, else the target net's max. Override it for another TD target.
        """
        if self.double_dqn:
            return q_next_target.gather(-1, q_next_online().argmax(-1, keepdim=True))
        return q_next_target.max(-1, keepdim=True).values

    def make_mixer(self) -> nn.Module | None:
        """The mixer of per-UAV chosen values into a team value (VDN, QMIX), called as
        `mixer(values)` or, with `uses_state`, `mixer(values, state)`; None: each UAV
        learns from its own reward."""
        return None

    def make_loss(self, actor: TensorDictSequential) -> TDParams:
        """The learner's parameters (and target copies) with its TD loss (algos.losses)."""
        mixer = self.make_mixer()
        if mixer is not None:
            in_keys = [CHOSEN_VALUE_KEY, *(["state"] if self.uses_state else [])]
            mixer = TensorDictModule(mixer, in_keys=in_keys, out_keys=[TEAM_VALUE_KEY])
        return TDParams(actor, self, self.config, mixer)

    def make_target_updater(self, loss: TDParams) -> SoftUpdate | HardUpdate:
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
