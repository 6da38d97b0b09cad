"""The UAV search environment: a batched TorchRL env and a PettingZoo view of it.

`import envs` needs only torch, torchrl and tensordict. The PettingZoo view (which needs
pettingzoo and gymnasium) is imported on first use of `envs.UAVSearchParallelEnv`.
"""

from __future__ import annotations

from typing import Any

from envs.config import ConfigError, EnvConfig
from envs.uav_search import UAVSearchEnv

__all__ = ["ConfigError", "EnvConfig", "UAVSearchEnv", "UAVSearchParallelEnv"]


def __getattr__(name: str) -> Any:
    # Module-level __getattr__ (PEP 562) runs only for names not found otherwise, so the
    # TorchRL env pays nothing for the optional PettingZoo dependency.
    if name == "UAVSearchParallelEnv":
        from envs.pettingzoo_env import UAVSearchParallelEnv

        globals()[name] = UAVSearchParallelEnv  # later lookups skip this hook
        return UAVSearchParallelEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
