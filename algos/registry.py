"""The algorithm registry: the only list of algorithms.

The Hydra `algo` group's schemas, the CLI's allowed names, table columns and their
order, plot styles, the Makefile and CI grids (`python -m algos.registry`) and the
parametrised tests all read `ALGORITHMS`. Adding an algorithm is one module (its
`Algorithm` subclass and, if it has fields of its own, its config dataclass), one line
in `_ENTRIES` and one YAML in `conf/algo/`.
"""

from __future__ import annotations

from algos.base import Algorithm
from algos.dqn import DQN, DoubleDQN, DuelingDQN
from algos.mixers import QMIX, VDN
from algos.podqn import PODQN
from algos.ppo import IPPO, MAPPO
from algos.random_policy import Random
from algos.references import KeepYaw, Lawnmower, Oracle, PriorSeek

_ENTRIES: tuple[type[Algorithm], ...] = (
    *(Random, DQN, DoubleDQN, DuelingDQN, VDN, QMIX, PODQN),  # the paper's, Table 4's order
    *(IPPO, MAPPO),  # SPEC §10: on-policy learners built for the env's speed
    *(KeepYaw, PriorSeek, Lawnmower),  # the reference policies of SPEC §6
    Oracle,  # SPEC §9: reads the true targets; the ceiling, never the normaliser
)

ALGORITHMS: dict[str, type[Algorithm]] = {cls.name: cls for cls in _ENTRIES}
"""Name -> class, in table order: the paper's seven (Table 4's columns), references, oracle."""

DISPLAY_NAMES: dict[str, str] = {name: cls.display_name for name, cls in ALGORITHMS.items()}
LEARNERS: tuple[str, ...] = tuple(name for name, cls in ALGORITHMS.items() if cls.learns)
Q_LEARNERS: tuple[str, ...] = tuple(n for n in LEARNERS if not ALGORITHMS[n].on_policy)
"""The replay-buffer Q-learners (the paper's six): Table 1's values, target networks."""
ON_POLICY: tuple[str, ...] = tuple(n for n in LEARNERS if ALGORITHMS[n].on_policy)
REFERENCES: tuple[str, ...] = tuple(name for name, cls in ALGORITHMS.items() if cls.reference)
"""The normalised score's top (SPEC §6): never a ceiling entry such as the oracle."""
CEILINGS: tuple[str, ...] = tuple(name for name, cls in ALGORITHMS.items() if cls.ceiling)
NON_LEARNERS: tuple[str, ...] = tuple(name for name, cls in ALGORITHMS.items() if not cls.learns)


def get_algorithm(name: str) -> type[Algorithm]:
    if name not in ALGORITHMS:
        raise ValueError(f"algo.name must be one of {list(ALGORITHMS)}, got {name!r}")
    return ALGORITHMS[name]


def base_name(label: str) -> str:
    """The registry name of a run-folder label: `dqn@algo.lr=0.001` -> `dqn`."""
    return label.split("@", 1)[0]
