"""The uniform random policy (the paper's "Random" column): no network, no learning."""

from __future__ import annotations

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from algos.base import AlgoConfig, Algorithm
from algos.networks import ACTION_KEY


class UniformRandomActor(TensorDictModuleBase):
    """Writes a uniformly drawn action for every UAV (torch's global RNG, so seeded)."""

    def __init__(self, action_spec):
        super().__init__()
        self.action_spec = action_spec
        self.in_keys = []
        self.out_keys = [ACTION_KEY]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self.action_spec.rand(tensordict.shape)
        tensordict.set(ACTION_KEY, action.get(ACTION_KEY).to(tensordict.device))
        return tensordict


class Random(Algorithm):
    name = "random"
    display_name = "Random"
    colour = "#000000"
    config_class = AlgoConfig
    learns = False

    def make_network(self):
        raise TypeError("the random policy has no network")

    def make_actor(self):
        return UniformRandomActor(self.action_spec)
