"""The paper's Table 4 as data (SPEC §5), for side-by-side reports.

"Multiple UAV Collaborative Target Search by DRL", Drones 2025, 9(1):74, Table 4:
average targets found (of 15) and average episode reward, per number of UAVs and
algorithm. The paper reports a single number per cell (no seeds, no spread).
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Final

from algos.registry import ALGORITHMS

COMPARABILITY_NOTE: Final[str] = (
    "Only targets found is comparable with the paper: its reward scale depends on base "
    "reward magnitudes the paper does not give (SPEC §5)."
)

ALGOS: Final[tuple[str, ...]] = tuple(ALGORITHMS)
"""Every registry entry, in table order (the paper's seven first)."""

N_UAVS: Final[tuple[int, ...]] = (3, 4, 5)
"""UAV counts of the paper's three scenarios."""

PAPER_SCENARIO: Final[str] = "paper"
"""The scenario whose tables show the paper's numbers beside ours."""

PAPER_METRICS: Final[tuple[str, ...]] = ("targets_found", "episode_reward")
"""Metrics the paper's Table 4 reports."""


def _row(**values: float) -> MappingProxyType[str, float]:
    """One Table 4 row, keyed by registry name."""
    return MappingProxyType(values)


TABLE4: Final = MappingProxyType(
    {
        "targets_found": MappingProxyType(
            {
                3: _row(
                    random=7.3,
                    dqn=5.9,
                    double_dqn=6.00,
                    dueling_dqn=4.8,
                    vdn=8.50,
                    qmix=12.35,
                    podqn=15.0,
                ),
                4: _row(
                    random=7.85,
                    dqn=8.55,
                    double_dqn=10.4,
                    dueling_dqn=12.55,
                    vdn=10.9,
                    qmix=13.7,
                    podqn=14.9,
                ),
                5: _row(
                    random=13.35,
                    dqn=6.3,
                    double_dqn=10.4,
                    dueling_dqn=15.0,
                    vdn=14.0,
                    qmix=14.25,
                    podqn=15.0,
                ),
            }
        ),
        "episode_reward": MappingProxyType(
            {
                3: _row(
                    random=-74.35,
                    dqn=-489.5,
                    double_dqn=-429.0,
                    dueling_dqn=-1479.0,
                    vdn=-451.0,
                    qmix=-348.5,
                    podqn=1248.05,
                ),
                4: _row(
                    random=-61.2,
                    dqn=-1336.0,
                    double_dqn=-226.0,
                    dueling_dqn=-1219.5,
                    vdn=27.0,
                    qmix=-790.0,
                    podqn=1237.0,
                ),
                5: _row(
                    random=-56.6,
                    dqn=-2446.0,
                    double_dqn=-384.0,
                    dueling_dqn=1210.95,
                    vdn=-348.0,
                    qmix=-207.55,
                    podqn=1443.0,
                ),
            }
        ),
    }
)
"""TABLE4[metric][n_uavs][algo] -> the paper's value (absent for entries not in the paper)."""


def paper_value(metric: str, n_uavs: int, algo: str) -> float | None:
    """The paper's Table 4 value for one cell, or None where the paper has none."""
    return TABLE4.get(metric, {}).get(n_uavs, {}).get(algo)


def display_name(label: str) -> str:
    """Human-readable name of a registry entry or run label: `dqn@algo.lr=0.001` reads
    `DQN [lr=0.001]` (an `algo.` key is the entry's own field, so its prefix is dropped;
    other overrides such as `hparams=paper` stay as written)."""
    name, _, variant = label.partition("@")
    cls = ALGORITHMS.get(name)
    shown = cls.display_name if cls is not None else name
    if not variant:
        return shown
    fields = ",".join(part.removeprefix("algo.") for part in variant.split(","))
    return f"{shown} [{fields}]"
