"""Name -> algorithm class. Drives the Hydra `algo` group, the CLI and the tests."""

from __future__ import annotations

from algos.base import Algorithm
from algos.dqn import DQN, DoubleDQN, DuelingDQN
from algos.mixers import QMIX, VDN
from algos.podqn import PODQN
from algos.random_policy import Random
from algos.references import KeepYaw, Lawnmower, PriorSeek

ALGORITHMS: dict[str, type[Algorithm]] = {
    cls.name: cls
    for cls in (Random, DQN, DoubleDQN, DuelingDQN, VDN, QMIX, PODQN, KeepYaw, PriorSeek, Lawnmower)
}
"""In the paper's column order (Table 4), then the reference policies of SPEC §6."""

DISPLAY_NAMES = {
    "random": "Random",
    "dqn": "DQN",
    "double_dqn": "Double DQN",
    "dueling_dqn": "Dueling DQN",
    "vdn": "VDN",
    "qmix": "QMIX",
    "podqn": "PODQN",
}


def get_algorithm(name: str) -> type[Algorithm]:
    if name not in ALGORITHMS:
        raise ValueError(f"algo.name must be one of {list(ALGORITHMS)}, got {name!r}")
    return ALGORITHMS[name]
