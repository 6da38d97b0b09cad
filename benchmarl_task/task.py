"""The BenchMARL task for `UAVSearchEnv`, modelled on BenchMARL's own VMAS tasks.

`make_task("search", n_uavs=3)` (or `UAVSearchTask.SEARCH.get_task(env_config_dict(...))`)
gives a `TaskClass` whose config is every EnvConfig field of the scenario, so BenchMARL's
algorithms (MAPPO, IPPO, MASAC, ISAC, QMIX, VDN, IQL) train on the same dynamics as ours:

- one group, "agents" = ["uav_0", ..., "uav_{n-1}"], observation ("agents", "observation");
- discrete actions ("agents", "action"), 3 categories; no continuous actions, so
  MADDPG / IDDPG do not apply;
- `rewards="agents"`: only the per-UAV reward ("agents", "reward") is reported, since
  BenchMARL's RewardSum wants one reward per group; done/terminated/truncated stay at
  the root and BenchMARL's algorithms expand them to the group themselves;
- the global state "state" [4n + 3m] is the state spec (QMIX's mixer, MAPPO's and
  MASAC's centralised critics read it);
- the episode statistics ("stats", ...) ride along at the root, outside every spec that
  BenchMARL builds models from; `log_info` reports targets found to BenchMARL's loggers;
- `max_steps` = t_limit, no rendering, no action mask.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import torch
from benchmarl.environments import Task, TaskClass
from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import EnvBase

from benchmarl_task.scenarios import env_config_dict
from envs import EnvConfig, UAVSearchEnv

GROUP = "agents"


class UAVSearchClass(TaskClass):
    """A scenario of the UAV search suite; `config` holds every EnvConfig field."""

    def env_config(self) -> EnvConfig:
        return EnvConfig.from_kwargs(**copy.deepcopy(self.config))

    def get_env_fun(
        self,
        num_envs: int,
        continuous_actions: bool,
        seed: int | None,
        device,
    ) -> Callable[[], EnvBase]:
        config = self.env_config()  # validated here, before BenchMARL builds anything
        return lambda: UAVSearchEnv(
            num_envs=num_envs, device=device, seed=seed, config=config, rewards="agents"
        )

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(self.config["t_limit"])

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return {GROUP: [f"uav_{i}" for i in range(int(self.config["n_uavs"]))]}

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched
        return Composite({GROUP: spec[GROUP].clone()}, device=spec.device)

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None

    def state_spec(self, env: EnvBase) -> Composite | None:
        spec = env.full_observation_spec_unbatched
        return Composite({"state": spec["state"].clone()}, device=spec.device)

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    @staticmethod
    def log_info(batch: TensorDictBase) -> dict[str, float]:
        done = batch.get(("next", "done")).squeeze(-1)
        if not bool(done.any()):
            return {}
        found = batch.get(("next", "stats", "targets_found")).squeeze(-1)[done]
        return {"collection/info/targets_found": found.to(torch.float).mean().item()}

    @staticmethod
    def env_name() -> str:
        return "uav_search"


class UAVSearchTask(Task):
    """The scenario presets of conf/env (BenchMARL's enum of tasks of one environment).

    There are no BenchMARL task YAML files for them: build the config with
    `env_config_dict(name, ...)` and pass it to `get_task(config)`, or call `make_task`.
    """

    DYNAMIC = None
    PAPER = None
    SEARCH = None
    UNKNOWN = None
    # SPEC §8.5: the realism scenarios.
    NOISY = None
    COMMS = None
    WINDY = None
    OBSTACLES = None

    @staticmethod
    def associated_class():
        return UAVSearchClass


def make_task(scenario: str, **overrides: Any) -> UAVSearchClass:
    """The task of conf/env/<scenario>.yaml with EnvConfig overrides (e.g. n_uavs=4).

    Any scenario file works, also one that `UAVSearchTask` does not list.
    """
    config = env_config_dict(scenario, **overrides)
    member = UAVSearchTask.__members__.get(scenario.upper())
    if member is not None:
        return member.get_task(config=config)
    return UAVSearchClass(name=scenario.upper(), config=config)
