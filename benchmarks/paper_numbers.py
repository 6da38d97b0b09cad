"""The paper's Table 4 as data (SPEC §5), for side-by-side reports.

"Multiple UAV Collaborative Target Search by DRL", Drones 2025, 9(1):74, Table 4:
average targets found (of 15) and average episode reward, per number of UAVs and
algorithm. The paper reports a single number per cell (no seeds, no spread).
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Final

from algos.registry import ALGORITHMS
from algos.registry import DISPLAY_NAMES as REGISTRY_DISPLAY_NAMES

COMPARABILITY_NOTE: Final[str] = (
    "Only targets found is comparable with the paper: its reward scale depends on base "
    "reward magnitudes the paper does not give (SPEC §5)."
)

ALGOS: Final[tuple[str, ...]] = tuple(
    name for name, cls in ALGORITHMS.items() if not getattr(cls, "reference", False)
)
"""Algorithm ids in the paper's column order (the registry without SPEC §6's references)."""

DISPLAY_NAMES: Final = MappingProxyType(dict(REGISTRY_DISPLAY_NAMES))
"""Column titles, from the algorithm registry."""

N_UAVS: Final[tuple[int, ...]] = (3, 4, 5)
"""UAV counts of the paper's three scenarios."""

PAPER_METRICS: Final[tuple[str, ...]] = ("targets_found", "episode_reward")
"""Metrics the paper's Table 4 reports."""


def _row(*values: float) -> MappingProxyType[str, float]:
    """One Table 4 row, values in `ALGOS` order."""
    return MappingProxyType(dict(zip(ALGOS, values, strict=True)))


TABLE4: Final = MappingProxyType(
    {
        "targets_found": MappingProxyType(
            {
                3: _row(7.3, 5.9, 6.00, 4.8, 8.50, 12.35, 15.0),
                4: _row(7.85, 8.55, 10.4, 12.55, 10.9, 13.7, 14.9),
                5: _row(13.35, 6.3, 10.4, 15.0, 14.0, 14.25, 15.0),
            }
        ),
        "episode_reward": MappingProxyType(
            {
                3: _row(-74.35, -489.5, -429.0, -1479.0, -451.0, -348.5, 1248.05),
                4: _row(-61.2, -1336.0, -226.0, -1219.5, 27.0, -790.0, 1237.0),
                5: _row(-56.6, -2446.0, -384.0, 1210.95, -348.0, -207.55, 1443.0),
            }
        ),
    }
)
"""TABLE4[metric][n_uavs][algo] -> the paper's value."""


def paper_value(metric: str, n_uavs: int, algo: str) -> float | None:
    """The paper's Table 4 value for one cell, or None where the paper has none."""
    return TABLE4.get(metric, {}).get(n_uavs, {}).get(algo)


def display_name(algo: str) -> str:
    """Human-readable algorithm name; unknown ids are shown as they are."""
    return DISPLAY_NAMES.get(algo, algo)
