"""Where `prior_seek` and `oracle` send each UAV when the prior has several clusters.

Table 3 lists one cluster: every UAV circles its centroid. A larger layout (`env=large`:
three clusters of Table 3's shape) would put that centroid between the clusters, where
nothing is. So the listed targets are split into clusters (single linkage: two targets
that one UAV at their midpoint would both see, i.e. closer than twice the sensor range,
share a cluster, and so does every chain of them), the UAVs
are dealt to the clusters in turn (UAV i to cluster i mod k, the largest cluster first),
and the UAVs of one cluster share its ring as all UAVs shared the one ring before: goal j
of n_c at SEEK_RADIUS from the centroid, at angle 2*pi*j/n_c. With one cluster that is
exactly the single-ring plan (the same goals, bit for bit).

Only the listed positions decide the clusters (the prior, SPEC §6); the oracle then takes
each cluster's centroid from the episode's actual positions of the same targets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

SEEK_RADIUS = 3.0
"""Goal i lies this far from its cluster's centroid, at angle 2*pi*j/n_c."""


def single_linkage(positions: torch.Tensor, link_distance: float) -> torch.Tensor:
    """Cluster label `[m]` (0..k-1, by first member) of every position `[m, 2]`."""
    near = torch.cdist(positions, positions) < link_distance  # [m, m], reflexive
    labels = torch.arange(len(positions))
    while True:  # propagate the smallest index through every chain of near pairs
        spread = torch.where(near, labels.unsqueeze(0), len(positions)).min(dim=-1).values
        if torch.equal(spread, labels):
            break
        labels = spread
    return torch.unique(labels, return_inverse=True)[1]


def ring(n: int) -> torch.Tensor:
    """Goal offsets `[n, 2]`: SEEK_RADIUS from a centroid at angle 2*pi*j/n."""
    angle = 2 * math.pi * torch.arange(n, dtype=torch.float32) / n
    return SEEK_RADIUS * torch.stack((torch.cos(angle), torch.sin(angle)), dim=-1)


@dataclass(frozen=True)
class ClusterPlan:
    """Which targets make each cluster, and which cluster and ring offset each UAV gets."""

    members: tuple[torch.Tensor, ...]
    """Per cluster (largest first), the indices of its targets in the targets file."""
    assignment: torch.Tensor
    """`[n]`: the cluster of UAV i (i mod k)."""
    offsets: torch.Tensor
    """`[n, 2]`: UAV i's goal relative to its cluster's centroid."""

    def centroids(self, positions: torch.Tensor) -> torch.Tensor:
        """Each cluster's centroid `[*, k, 2]` from target positions `[*, m, 2]`."""
        if len(self.members) == 1:  # the single-ring plan's own reduction, bit for bit
            return positions.mean(dim=-2, keepdim=True)
        return torch.stack([positions[..., idx, :].mean(dim=-2) for idx in self.members], -2)

    def goals(self, positions: torch.Tensor) -> torch.Tensor:
        """Every UAV's goal `[*, n, 2]` around its cluster, from positions `[*, m, 2]`."""
        centroids = self.centroids(positions)
        return centroids[..., self.assignment.to(positions.device), :] + self.offsets.to(positions)


def cluster_plan(listed: torch.Tensor, n_uavs: int, link_distance: float) -> ClusterPlan:
    """The plan for `n_uavs` UAVs over the listed positions `[m, 2]`."""
    labels = single_linkage(listed.to(torch.float32), link_distance)
    clusters = [torch.nonzero(labels == c).flatten() for c in range(int(labels.max()) + 1)]
    clusters.sort(key=len, reverse=True)  # stable: equal sizes keep file order
    assignment = torch.arange(n_uavs) % len(clusters)
    offsets = torch.zeros(n_uavs, 2)
    for c in range(len(clusters)):
        mine = assignment == c
        if mine.any():
            offsets[mine] = ring(int(mine.sum()))
    return ClusterPlan(tuple(clusters), assignment, offsets)
