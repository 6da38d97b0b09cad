"""PODQN, the paper's six baselines and reference policies, composed from TorchRL pieces."""

from algos.base import AlgoConfig, Algorithm, LearnerConfig, RecurrentConfig
from algos.registry import ALGORITHMS, DISPLAY_NAMES, get_algorithm

__all__ = [
    "ALGORITHMS",
    "DISPLAY_NAMES",
    "AlgoConfig",
    "Algorithm",
    "LearnerConfig",
    "RecurrentConfig",
    "get_algorithm",
]
