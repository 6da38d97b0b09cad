"""The UAV search environment: a batched TorchRL env and a PettingZoo view of it."""

from envs.config import ConfigError, EnvConfig
from envs.pettingzoo_env import UAVSearchParallelEnv
from envs.uav_search import UAVSearchEnv

__all__ = ["ConfigError", "EnvConfig", "UAVSearchEnv", "UAVSearchParallelEnv"]
