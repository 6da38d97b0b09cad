"""The UAV search environment: a batched TorchRL env and a PettingZoo view of it."""

from envs.config import ConfigError, EnvConfig
from envs.uav_search import UAVSearchEnv

__all__ = ["ConfigError", "EnvConfig", "UAVSearchEnv"]
