"""IPPO and MAPPO (SPEC §10): clipped PPO with one policy shared by every UAV.

De Witt et al. (2020, IPPO) and Yu et al. (2022, MAPPO, "The Surprising Effectiveness of
PPO in Cooperative Multi-Agent Games"). Both learn from each UAV's own reward with a
`MultiAgentMLP` policy shared by all UAVs (parameter sharing, as PODQN), a per-UAV value
(GAE per agent) and TorchRL's `ClipPPOLoss`. They differ in the critic only:

- IPPO's critic reads the UAV's own observation;
- MAPPO's is centralised: it reads every UAV's observation, concatenated (TorchRL's
  `MultiAgentMLP(centralized=True)`). Not the global "state": that holds the true target
  positions, which no UAV observes on drawn layouts, so a critic reading it would value
  what the team cannot know, and the comparison with IPPO would mix two changes (more
  inputs and privileged ones). Concatenated observations are what the team could share.

Greedy evaluation takes the argmax of the policy's logits (the Categorical's mode under
`ExplorationType.DETERMINISTIC`), where the Q-learners take the argmax of Q (SPEC §10).
They train on many envs at once (`num_envs`, in the hundreds) through the on-policy loop
(`algos.training.on_policy`); the budget stays frames, as for every learner.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from algos.base import Algorithm
from algos.networks import ACTION_KEY, ACTION_VALUE_KEY, OBS_KEY
from conf.algo_base import AlgoConfig
from conf.checks import (
    Rule,
    nonnegative_float,
    one_of,
    positive_float,
    positive_int,
    unit_interval,
)

LOG_PROB_KEY = ("agents", "action_log_prob")
VALUE_KEY = ("agents", "state_value")
ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}


@dataclass
class PPOConfig(AlgoConfig):
    """IPPO and MAPPO. Defaults: MAPPO's paper (Yu et al. 2022) where it fixes a value,
    then what a first scan on `unknown` found (README "On-policy learners")."""

    name: str = "ippo"
    lr: float = 1e-3
    """Adam learning rate of the policy and the critic (one optimizer)."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE's lambda (per-agent advantages)."""
    clip_epsilon: float = 0.2
    """PPO's ratio clip."""
    entropy_coef: float = 0.01
    """Weight of the policy-entropy bonus."""
    critic_coef: float = 1.0
    """Weight of the critic's loss (smooth L1 to the GAE value target)."""
    epochs: int = 5
    """Passes over each collected batch."""
    minibatches: int = 4
    """Minibatches per pass: each holds a quarter of the batch's frames by default."""
    num_envs: int = 200
    """At most this many envs collected side by side, each for one episode's t_limit steps
    (replaces budget.num_envs for this learner): the batch is the most envs up to it whose
    episodes divide the evaluation interval, so evaluations fall where every learner's do
    (`conf.resources.collection_envs`: 80 envs at the default budget, 200 at budget=paper)."""
    hidden: int = 64
    """Width of both hidden layers of the policy and of the critic."""
    activation: str = "tanh"
    """Hidden activation of both networks: tanh (MAPPO's) | relu."""
    reward_scale: float = 0.01
    """Multiplies rewards inside the loss only; reported rewards stay in env units."""
    grad_clip: float = 1.0
    """Gradient-norm clipping threshold."""

    RULES: ClassVar[dict[str, Rule]] = {
        **AlgoConfig.RULES,
        "lr": positive_float(),
        "gamma": unit_interval(),
        "gae_lambda": unit_interval(),
        "clip_epsilon": positive_float(),
        "entropy_coef": nonnegative_float(),
        "critic_coef": positive_float(),
        "epochs": positive_int(),
        "minibatches": positive_int(),
        "num_envs": positive_int(),
        "hidden": positive_int(),
        "activation": one_of(*ACTIVATIONS),
        "reward_scale": positive_float(),
        "grad_clip": positive_float(),
    }
    UPDATE_NOT_COMPILED: ClassVar[str] = "trains through the on-policy loop (eager)"


class IPPO(Algorithm):
    """Shared policy, per-UAV critic on the UAV's own observation."""

    name = "ippo"
    display_name = "IPPO"
    colour = "#8C564B"
    config_class = PPOConfig
    on_policy = True
    centralised_critic: ClassVar[bool] = False

    def _mlp(self, outputs: int, centralised: bool) -> MultiAgentMLP:
        return MultiAgentMLP(
            n_agent_inputs=self.obs_dim,
            n_agent_outputs=outputs,
            n_agents=self.n_agents,
            centralized=centralised,
            share_params=True,
            depth=2,
            num_cells=self.config.hidden,
            activation_class=ACTIVATIONS[self.config.activation],
        )

    def make_network(self) -> TensorDictModule:
        """The policy's logits, written where the Q-learners write Q (greedy = argmax)."""
        return TensorDictModule(
            self._mlp(self.n_actions, False), in_keys=[OBS_KEY], out_keys=[ACTION_VALUE_KEY]
        )

    def make_actor(self) -> ProbabilisticActor:
        """Samples from Categorical(logits) in collection, takes its mode in evaluation."""
        return ProbabilisticActor(
            module=self.make_network(),
            in_keys={"logits": ACTION_VALUE_KEY},
            out_keys=[ACTION_KEY],
            spec=self.action_spec,
            distribution_class=torch.distributions.Categorical,
            return_log_prob=True,
            log_prob_key=LOG_PROB_KEY,
        )

    def make_exploration(self) -> None:
        return None  # the policy's own distribution explores

    def make_critic(self) -> TensorDictModule:
        return TensorDictModule(
            self._mlp(1, self.centralised_critic), in_keys=[OBS_KEY], out_keys=[VALUE_KEY]
        )

    def make_loss(self, actor: ProbabilisticActor) -> ClipPPOLoss:
        """ClipPPOLoss over the shared policy and the critic, reading the per-agent keys
        (the env's done flags are expanded to the agents by `on_policy.advantages`)."""
        config = self.config
        loss = ClipPPOLoss(
            actor_network=actor,
            critic_network=self.make_critic(),
            clip_epsilon=config.clip_epsilon,
            entropy_coeff=config.entropy_coef,
            critic_coeff=config.critic_coef,
            normalize_advantage=True,
            normalize_advantage_exclude_dims=(-2,),  # per agent, not pooled over agents
        )
        loss.set_keys(
            reward=("agents", "reward"),
            action=ACTION_KEY,
            sample_log_prob=LOG_PROB_KEY,
            value=VALUE_KEY,
            done=("agents", "done"),
            terminated=("agents", "terminated"),
        )
        return loss

    def make_advantage(self, loss: ClipPPOLoss) -> GAE:
        """GAE on the loss's critic, per agent: writes "advantage" and "value_target"."""
        gae = GAE(
            gamma=self.config.gamma,
            lmbda=self.config.gae_lambda,
            value_network=loss.critic_network,
            average_gae=False,
        )
        gae.set_keys(
            reward=("agents", "reward"),
            value=VALUE_KEY,
            done=("agents", "done"),
            terminated=("agents", "terminated"),
        )
        return gae

    def env_transforms(self) -> list:
        return []

    def replay_keys(self) -> list:
        raise TypeError(f"{self.name} is on-policy: it keeps no replay buffer")


class MAPPO(IPPO):
    """Shared policy, centralised critic on every UAV's observation."""

    name = "mappo"
    display_name = "MAPPO"
    colour = "#E377C2"
    centralised_critic = True
