"""Reference policies on the realism axes (SPEC §8): they steer around known discs.

Measured (obstacles scenario with apf=false so a UAV can enter a disc, 200 episodes,
n = 3, seed 0): obstacle_steps per episode prior_seek 8.95 straight vs 4.76 with the
detour, lawnmower 10.35 vs 5.56; with the env's potential field on no UAV entered a
disc either way (the push at a disc's edge, mu * v / d_min = 1.6, exceeds the speed).
"""

from __future__ import annotations

import math

import pytest
import torch

from algos import AlgoConfig, get_algorithm
from algos.references import detour_goal
from algos.training.components import with_transforms
from algos.training.evaluation import episode_stats, greedy_rollout
from benchmarks import reference_policies
from benchmarl_task.scenarios import env_config
from envs import UAVSearchEnv

DISC = torch.tensor([[20.0, 10.0, 3.0]])


def test_without_discs_the_goal_is_unchanged():
    goal = torch.tensor([[[30.0, 10.0]]])
    assert torch.equal(detour_goal(torch.tensor([[[10.0, 10.0]]]), goal, None), goal)


def test_a_disc_just_ahead_bends_the_course_sideways():
    # UAV at (15, 10), goal (30, 10), disc at (20, 10) r 3: edge 2 ahead, weight 2 * (1 - 2/4)
    # = 1 along the tangent; the goal is straight on, so either side is fine, not straight.
    steering = detour_goal(torch.tensor([[[15.0, 10.0]]]), torch.tensor([[[30.0, 10.0]]]), DISC)
    course = steering[0, 0] - torch.tensor([15.0, 10.0])
    torch.testing.assert_close(course.abs(), torch.tensor([1.0, 1.0]))


def test_a_disc_behind_or_far_changes_nothing():
    # Behind: UAV (24, 10) heading for (40, 10) has the disc at its back (edge 1).
    # Far: UAV (5, 10) heading for (45, 10) has it ahead but its edge 12 > DETOUR_RANGE.
    for start, goal in (((24.0, 10.0), (40.0, 10.0)), ((5.0, 10.0), (45.0, 10.0))):
        start, goal = torch.tensor([[start]]), torch.tensor([[goal]])
        bearing = (goal - start) / torch.linalg.vector_norm(goal - start)
        torch.testing.assert_close(detour_goal(start, goal, DISC), start + bearing)


def obstacle_steps(name: str, detour: bool) -> float:
    config = env_config("obstacles", apf=False)
    base = UAVSearchEnv(num_envs=100, seed=0, config=config)
    algo = get_algorithm(name)(AlgoConfig(name=name), base)
    if not detour:
        algo.discs = None
    stats = episode_stats(greedy_rollout(algo.make_actor(), with_transforms(base, algo), 0, 50))
    return stats["obstacle_steps"].float().mean().item()


@pytest.mark.parametrize("name", ["prior_seek", "lawnmower"])
def test_the_detour_keeps_references_out_of_the_discs(name):
    assert obstacle_steps(name, detour=True) < 0.75 * obstacle_steps(name, detour=False)


def test_reference_policies_cover_the_realism_scenarios(tmp_path):
    rows = reference_policies.main(
        ["--out", str(tmp_path / "r.csv"), "--episodes", "4", "--n-uavs", "2"]
    )
    scenarios = {row["scenario"] for row in rows}
    assert {"noisy", "comms", "windy", "obstacles"} <= scenarios
    assert all(math.isfinite(row["targets_found"]) for row in rows)
