"""PODQN and the paper's six baselines, composed from TorchRL modules and losses."""

from algos.base import AlgoConfig, Algorithm
from algos.registry import ALGORITHMS, DISPLAY_NAMES, get_algorithm

__all__ = ["ALGORITHMS", "DISPLAY_NAMES", "AlgoConfig", "Algorithm", "get_algorithm"]
