"""The algorithm interface: one network hook, TorchRL pieces for everything else.

An algorithm says which network maps observations to per-UAV action values
(`make_network`) and, where it differs from independent per-UAV DQN, which loss trains
it (`make_loss`). The training loop (`algos.trainer`) does the rest identically for
every algorithm, so comparisons differ only where the algorithms do.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.data import Composite, Unbounded
from torchrl.envs import EnvBase, InitTracker, TensorDictPrimer, Transform
from torchrl.modules import EGreedyModule, QValueModule
from torchrl.objectives import HardUpdate, LossModule, SoftUpdate

from algos.losses import RecurrentTDLoss, ScaledDQNLoss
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


class Algorithm(ABC):
    """Base class; subclasses implement `make_network` and may override `make_loss`."""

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
    double_dqn: ClassVar[bool] = False
    """Bootstrap with the online argmax evaluated by the target net (Eq. 12)."""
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

    def make_loss(self, actor: TensorDictSequential) -> LossModule:
        """Independent per-UAV TD loss with the UAV's own reward (DQN family, PODQN).

        Recurrent agents get `RecurrentTDLoss`: DQNLoss would bootstrap from a zeroed
        hidden state (algos/losses.py says why).
        """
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
