"""Hand-computed dynamics, reward, episode-end and configuration cases (SPEC §2).

Every expected number is worked out by hand in the test from the rules of SPEC §2, never
by calling the env's own helpers. With the default weights a found target pays
a_t * r_t = 100 (split among its finders), the all-found bonus is a_t * r_all = 100
(split over all n UAVs), the move cost is a_move * r_move = 1, being outside costs
a_out * r_out = 30 and colliding costs a_col * r_col = 50.
"""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs, step_mdp

from envs import ConfigError, EnvConfig, UAVSearchEnv

PI32 = float(torch.tensor(math.pi, dtype=torch.float32))  # float32's pi, just above math.pi
ATOL = 1e-5


# -- helpers -----------------------------------------------------------------------------
def write_targets(path, rows):
    """rows: (determinate, x, y) tuples -> a targets CSV at path; returns the path."""
    lines = ["id,determinate,x,y"]
    lines += [f"{i + 1},{str(d).lower()},{x},{y}" for i, (d, x, y) in enumerate(rows)]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def make_env(tmp_path, targets=((True, 25.0, 25.0),), **kwargs):
    kwargs.setdefault("seed", 0)
    return UAVSearchEnv(targets_file=write_targets(tmp_path / "targets.csv", targets), **kwargs)


def place(env, positions, yaw, **extra):
    """Overwrite the UAVs (one batch row, broadcast) and return the observation."""
    return env.set_world(
        positions=torch.tensor(positions, dtype=torch.float32),
        yaw=torch.tensor(yaw, dtype=torch.float32),
        **extra,
    )


def step(env, actions):
    batch, n = env.batch_size[0], env.n_uavs
    action = torch.as_tensor(actions, dtype=torch.int64).expand(batch, n)
    td = TensorDict({"agents": TensorDict({"action": action}, batch_size=(batch, n))}, (batch,))
    return env.step(td)["next"]


def close(actual, expected, atol=ATOL):
    # float32 state: an absolute 1e-5 plus float32 rounding of the magnitude (~2 ulp).
    torch.testing.assert_close(
        actual.to(torch.float64),
        torch.tensor(expected, dtype=torch.float64),
        atol=atol,
        rtol=2.5e-7,
    )


def agent_rewards(out):
    return out["agents", "reward"][..., 0]


# -- flight and turning ------------------------------------------------------------------
def test_straight_flight_moves_by_cos_sin_of_yaw(tmp_path):
    env = make_env(tmp_path, n_uavs=3)
    place(env, [[10.0, 10.0], [20.0, 30.0], [40.0, 10.0]], [0.3, -2.0, math.pi / 2])
    step(env, [0, 0, 0])
    close(
        env.world["positions"][0],
        [
            [10.0 + math.cos(0.3), 10.0 + math.sin(0.3)],
            [20.0 + math.cos(-2.0), 30.0 + math.sin(-2.0)],
            [40.0, 11.0],
        ],
    )
    close(env.world["yaw"][0], [0.3, -2.0, math.pi / 2])


def test_five_straight_steps_east(tmp_path):
    env = make_env(tmp_path, n_uavs=1)
    place(env, [[10.0, 10.0]], [0.0])
    for k in range(1, 6):
        step(env, [0])
        close(env.world["positions"][0], [[10.0 + k, 10.0]])
    assert env.world["t"].item() == 5


def test_speed_scales_the_flight(tmp_path):
    env = make_env(tmp_path, n_uavs=1, speed=2.5)
    place(env, [[10.0, 10.0]], [math.pi / 2])
    step(env, [0])
    close(env.world["positions"][0], [[10.0, 12.5]])


def test_turn_left_is_plus_ten_degrees_and_right_minus_ten(tmp_path):
    ten = math.radians(10.0)
    env = make_env(tmp_path, n_uavs=2)
    place(env, [[10.0, 10.0], [20.0, 30.0]], [0.0, 0.0])
    step(env, [1, 2])
    close(env.world["yaw"][0], [ten, -ten])
    # The new yaw is used for this very step's move.
    close(
        env.world["positions"][0],
        [
            [10.0 + math.cos(ten), 10.0 + math.sin(ten)],
            [20.0 + math.cos(ten), 30.0 - math.sin(ten)],
        ],
    )


def test_nine_left_turns_make_a_quarter_circle(tmp_path):
    env = make_env(tmp_path, n_uavs=1)
    place(env, [[10.0, 10.0]], [0.0])
    for _ in range(9):
        step(env, [1])
    close(env.world["yaw"][0], [math.pi / 2])
    dx = sum(math.cos(math.radians(10 * k)) for k in range(1, 10))
    dy = sum(math.sin(math.radians(10 * k)) for k in range(1, 10))
    close(env.world["positions"][0], [[10.0 + dx, 10.0 + dy]])


def in_yaw_range(yaw):
    yaw = yaw.to(torch.float64)
    return bool(((yaw > -math.pi) & (yaw <= PI32)).all())


def test_yaw_wraps_across_pi(tmp_path):
    env = make_env(tmp_path, n_uavs=2)
    place(env, [[10.0, 10.0], [20.0, 30.0]], [math.radians(170.0), math.radians(-170.0)])
    step(env, [1, 2])  # 180 and -180 degrees: both are pi in (-pi, pi]
    assert in_yaw_range(env.world["yaw"])
    close(env.world["yaw"].abs()[0], [math.pi, math.pi])
    step(env, [1, 2])  # 190 -> -170 and -190 -> 170 degrees
    assert in_yaw_range(env.world["yaw"])
    close(env.world["yaw"][0], [math.radians(-170.0), math.radians(170.0)])


def test_minus_pi_becomes_pi_and_pi_stays(tmp_path):
    env = make_env(tmp_path, n_uavs=2)
    place(env, [[10.0, 10.0], [20.0, 30.0]], [-math.pi, math.pi])
    step(env, [0, 0])
    assert env.world["yaw"][0].tolist() == [PI32, PI32]
    close(env.world["positions"][0], [[9.0, 10.0], [19.0, 30.0]])


def test_yaw_stays_in_range_over_full_turns(tmp_path):
    env = make_env(tmp_path, n_uavs=2, t_limit=200)
    place(env, [[25.0, 25.0], [10.0, 40.0]], [0.0, 0.0])
    for k in range(1, 73):  # two full circles each way
        step(env, [1, 2])
        assert in_yaw_range(env.world["yaw"]), env.world["yaw"]
        expected = math.remainder(math.radians(10.0 * k), 2 * math.pi)
        got = env.world["yaw"][0]
        # Same angle as k * 10 degrees (compare on the circle: +-pi are the same point).
        close(
            torch.stack((got.cos(), got.sin())),
            [[math.cos(expected)] * 2, [math.sin(expected), -math.sin(expected)]],
            atol=1e-4,
        )


# -- artificial potential field ----------------------------------------------------------
# (positions, expected push on UAV 0) for two UAVs flying north (yaw pi/2); UAV 1 gets
# the opposite push. Magnitude mu * v / max(d, d_min) with mu = 0.8, v = 1, d_min = 0.5.
APF_CASES = {
    "d=2 along x": ([[10.0, 10.0], [12.0, 10.0]], [-0.4, 0.0]),
    "d=sqrt2 diagonal": ([[10.0, 10.0], [11.0, 11.0]], [-0.4, -0.4]),
    "d=0.3 < d_min": ([[10.0, 10.0], [10.3, 10.0]], [-1.6, 0.0]),
    "d=rho0 exactly": ([[10.0, 10.0], [13.0, 10.0]], [-0.8 / 3, 0.0]),
    "d just above rho0": ([[10.0, 10.0], [13.01, 10.0]], [0.0, 0.0]),
    "d=2 along y": ([[10.0, 12.0], [10.0, 10.0]], [0.0, 0.4]),
}


@pytest.mark.parametrize("case", list(APF_CASES))
def test_apf_push_is_mu_v_over_distance(tmp_path, case):
    positions, push = APF_CASES[case]
    env = make_env(tmp_path, n_uavs=2)
    place(env, positions, [math.pi / 2, math.pi / 2])
    step(env, [0, 0])
    (x0, y0), (x1, y1) = positions
    close(
        env.world["positions"][0],
        [[x0 + push[0], y0 + 1.0 + push[1]], [x1 - push[0], y1 + 1.0 - push[1]]],
    )


def test_apf_scales_with_mu_and_speed(tmp_path):
    env = make_env(tmp_path, n_uavs=2, mu=0.5, speed=2.0)
    place(env, [[10.0, 10.0], [12.0, 10.0]], [math.pi / 2, math.pi / 2])
    step(env, [0, 0])
    # push = 0.5 * 2 / 2 = 0.5; flight 2 north
    close(env.world["positions"][0], [[9.5, 12.0], [12.5, 12.0]])


def test_apf_superposes_over_neighbours(tmp_path):
    env = make_env(tmp_path, n_uavs=3)
    place(env, [[10.0, 10.0], [12.0, 10.0], [14.0, 10.0]], [math.pi / 2] * 3)
    step(env, [0, 0, 0])
    # UAV 1 is pushed equally from both sides; UAVs 0 and 2 are 4 > rho0 apart.
    close(env.world["positions"][0], [[9.6, 11.0], [12.0, 11.0], [14.4, 11.0]])


def test_apf_off(tmp_path):
    env = make_env(tmp_path, n_uavs=2, apf=False)
    place(env, [[10.0, 10.0], [10.3, 10.0]], [math.pi / 2, math.pi / 2])
    step(env, [0, 0])
    close(env.world["positions"][0], [[10.0, 11.0], [10.3, 11.0]])


@pytest.mark.parametrize("n_coincident", [2, 3])
def test_coincident_uavs_get_finite_opposite_nonzero_pushes(tmp_path, n_coincident):
    n = n_coincident + 1  # plus one UAV far away
    env = make_env(tmp_path, n_uavs=n)
    start = [[20.0, 20.0]] * n_coincident + [[45.0, 5.0]]
    place(env, start, [math.pi / 2] * n)
    step(env, [0] * n)
    flight = torch.tensor([0.0, 1.0])
    push = env.world["positions"][0] - torch.tensor(start) - flight
    assert torch.isfinite(push).all()
    close(push[-1], [0.0, 0.0])  # the far UAV is not pushed
    pushes = push[:n_coincident]
    assert (torch.linalg.vector_norm(pushes, dim=-1) > 0.5).all()
    close(pushes.sum(0), [0.0, 0.0])  # pairwise equal and opposite
    if n_coincident == 2:
        # each push has the bounded magnitude mu * v / d_min = 1.6, in opposite directions
        close(torch.linalg.vector_norm(pushes, dim=-1), [1.6, 1.6])
        close(pushes[0], (-pushes[1]).tolist())
    # deterministic: the same start gives the same pushes
    place(env, start, [math.pi / 2] * n)
    step(env, [0] * n)
    assert torch.equal(env.world["positions"][0] - torch.tensor(start) - flight, push)


def test_apf_keeps_close_uavs_from_colliding(tmp_path):
    env = make_env(tmp_path, n_uavs=2)
    place(env, [[10.0, 10.0], [10.5, 10.0]], [math.pi / 2, math.pi / 2])
    out = step(env, [0, 0])
    close(env.world["positions"][0], [[8.4, 11.0], [12.1, 11.0]])
    close(agent_rewards(out)[0], [-1.0, -1.0])
    assert out["stats", "collisions"].item() == 0


# -- detection ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("target", "found"),
    [
        ((17.4999, 10.0), True),
        ((17.5, 10.0), False),  # exactly sensor_range: found needs d < sensor_range
        ((17.5001, 10.0), False),
        ((10.0 + 4.5 * 0.99999, 10.0 + 6.0 * 0.99999), True),  # 3-4-5 triangle, just inside
        ((14.5, 16.0), False),  # sqrt(4.5^2 + 6^2) = 7.5 exactly
        ((2.4999, 10.0), False),
        ((2.5001, 10.0), True),
    ],
)
def test_detection_at_sensor_range(tmp_path, target, found):
    env = make_env(tmp_path, n_uavs=1)
    place(env, [[9.0, 10.0]], [0.0], targets=torch.tensor([[target]]))
    out = step(env, [0])  # the UAV moves to (10, 10) before detection
    assert bool(env.world["found"][0, 0]) is found
    assert out["stats", "targets_found"].item() == int(found)
    # n = m = 1: finding it pays 100 + the all-found bonus 100 / 1, minus the move cost.
    close(agent_rewards(out)[0], [199.0 if found else -1.0])
    assert bool(out["terminated"]) is found
    # the observed count c/m follows the same rule
    close(out["agents", "observation"][0, 0, 4], 1.0 if found else 0.0)


def test_detection_uses_the_position_after_the_move(tmp_path):
    env = make_env(tmp_path, n_uavs=1)
    # Target 7 away before the move, 8 away after it.
    place(env, [[10.0, 10.0]], [math.pi], targets=torch.tensor([[[17.0, 10.0]]]))
    out = step(env, [0])
    assert not env.world["found"].any()
    close(agent_rewards(out)[0], [-1.0])


# -- reward ------------------------------------------------------------------------------
def test_credit_is_split_among_finders(tmp_path):
    targets = ((True, 25.0, 25.0), (True, 15.0, 28.0), (True, 5.0, 45.0))
    env = make_env(tmp_path, targets=targets, n_uavs=3)
    place(env, [[19.0, 25.0], [31.0, 25.0], [40.0, 5.0]], [0.0, math.pi, 0.0])
    out = step(env, [0, 0, 0])
    # After the move: UAV 0 at (20, 25) sees T0 (d=5) and T1 (d=sqrt(34)=5.83); UAV 1 at
    # (30, 25) sees T0 (d=5) but not T1 (d=sqrt(234)); UAV 2 at (41, 5) sees nothing.
    # T0 is split 50/50, T1 goes to UAV 0 alone; T2 stays unfound (no bonus).
    close(agent_rewards(out)[0], [50.0 + 100.0 - 1.0, 50.0 - 1.0, -1.0])
    close(out["reward"][0], [197.0])
    assert env.world["found"][0].tolist() == [True, True, False]
    assert out["stats", "targets_found"].item() == 2
    # Found targets pay only once.
    out = step(env, [0, 0, 0])
    close(agent_rewards(out)[0], [-1.0, -1.0, -1.0])


def test_one_target_found_by_two_uavs_with_the_all_found_bonus(tmp_path):
    env = make_env(tmp_path, targets=((True, 25.0, 25.0),), n_uavs=3)
    place(env, [[19.0, 25.0], [31.0, 25.0], [40.0, 5.0]], [0.0, math.pi, 0.0])
    out = step(env, [0, 0, 0])
    bonus = 100.0 / 3
    close(agent_rewards(out)[0], [50.0 + bonus - 1.0, 50.0 + bonus - 1.0, bonus - 1.0])
    close(out["reward"][0], [100.0 + 100.0 - 3.0])
    assert out["terminated"].item() and out["done"].item() and not out["truncated"].item()


def test_all_found_terminates_and_pays_the_bonus_once(tmp_path):
    targets = ((True, 25.0, 25.0), (True, 45.0, 33.0))
    env = make_env(tmp_path, targets=targets, n_uavs=2, t_limit=50)
    place(env, [[19.0, 25.0], [40.0, 40.0]], [0.0, 0.0])
    expected = [
        [99.0, -1.0],  # UAV 0 at (20, 25) finds T0
        [-1.0, -1.0],  # UAV 1 at (42, 40): T1 is sqrt(58) = 7.6 away
        [50.0 - 1.0, 100.0 + 50.0 - 1.0],  # UAV 1 at (43, 40): sqrt(53) = 7.28 -> last one
        [-1.0, -1.0],  # stepping on: no second bonus
    ]
    for k, rewards in enumerate(expected, start=1):
        out = step(env, [0, 0])
        close(agent_rewards(out)[0], rewards)
        assert out["terminated"].item() is (k >= 3)
        assert out["done"].item() is (k >= 3)
        assert not out["truncated"].item()
        assert out["stats", "success_rate"].item() == (1.0 if k >= 3 else 0.0)
        if k == 3:
            assert out["stats", "episode_reward"].item() == pytest.approx(98.0 - 2.0 + 198.0)
            assert out["stats", "targets_found"].item() == 2
            assert out["stats", "episode_length"].item() == 3


def test_bonus_uses_the_configured_weights(tmp_path):
    env = make_env(tmp_path, n_uavs=2, a_t=2.0, r_t=3.0, r_all=7.0, a_move=0.5, r_move=4.0)
    place(env, [[19.0, 25.0], [40.0, 5.0]], [0.0, 0.0])
    out = step(env, [0, 0])
    # 2 * (3 * 1 + 7 / 2) - 2 and 2 * (7 / 2) - 2
    close(agent_rewards(out)[0], [11.0, 5.0])


def test_truncated_at_t_limit_and_not_terminated(tmp_path):
    env = make_env(tmp_path, n_uavs=1, t_limit=5)
    place(env, [[5.0, 5.0]], [math.pi / 2])
    for k in range(1, 6):
        out = step(env, [0])
        assert out["truncated"].item() is (k == 5)
        assert out["done"].item() is (k == 5)
        assert not out["terminated"].item()
        assert out["stats", "episode_length"].item() == k


def test_last_target_at_t_limit_is_terminated_not_truncated(tmp_path):
    env = make_env(tmp_path, targets=((True, 45.0, 33.0),), n_uavs=1, t_limit=3)
    place(env, [[40.0, 40.0]], [0.0])
    for _ in range(2):
        assert not step(env, [0])["done"].item()
    out = step(env, [0])  # (43, 40): sqrt(53) < 7.5
    assert out["terminated"].item() and out["done"].item()
    assert not out["truncated"].item()


def test_out_of_bounds_penalty_every_step_and_no_clamping(tmp_path):
    env = make_env(tmp_path, n_uavs=1, t_limit=50)
    place(env, [[0.5, 10.0]], [math.pi])
    rewards = []
    for _ in range(2):
        rewards.append(agent_rewards(step(env, [0])).item())
    close(env.world["positions"][0], [[-1.5, 10.0]])  # not clamped
    env.set_world(yaw=torch.tensor([0.0]))
    for _ in range(2):
        rewards.append(agent_rewards(step(env, [0])).item())
    close(env.world["positions"][0], [[0.5, 10.0]])  # came back in
    assert rewards == pytest.approx([-31.0, -31.0, -31.0, -1.0])
    assert env.world["out_of_bounds_steps"].item() == 3


def test_out_of_bounds_on_every_side_and_map_edges_count_as_inside(tmp_path):
    env = make_env(tmp_path, n_uavs=4)
    start = [[0.5, 25.0], [49.0, 15.0], [15.0, 0.5], [35.0, 49.0]]
    place(env, start, [math.pi, 0.0, -math.pi / 2, math.pi / 2])
    out = step(env, [0, 0, 0, 0])  # to (-0.5, 25), (50, 15), (15, -0.5), (35, 50)
    close(agent_rewards(out)[0], [-31.0, -1.0, -31.0, -1.0])
    out = step(env, [0, 0, 0, 0])  # to (-1.5, 25), (51, 15), (15, -1.5), (35, 51)
    close(agent_rewards(out)[0], [-31.0, -31.0, -31.0, -31.0])
    assert out["stats", "out_of_bounds_steps"].item() == 6


def test_out_of_bounds_uses_its_weights(tmp_path):
    env = make_env(tmp_path, n_uavs=1, a_out=2.0, r_out=4.0)
    place(env, [[0.5, 10.0]], [math.pi])
    close(agent_rewards(step(env, [0]))[0], [-9.0])


def test_collision_penalty_once_per_uav_per_step(tmp_path):
    env = make_env(tmp_path, n_uavs=4, apf=False)
    place(env, [[10.0, 10.0], [10.6, 10.0], [11.2, 10.0], [30.0, 5.0]], [math.pi / 2] * 4)
    for k in (1, 2):
        out = step(env, [0, 0, 0, 0])
        # UAV 1 has two neighbours within 1.0 but pays once; UAVs 0 and 2 are 1.2 apart.
        close(agent_rewards(out)[0], [-51.0, -51.0, -51.0, -1.0])
        close(out["reward"][0], [-154.0])
        assert out["stats", "collisions"].item() == 3 * k


def test_collision_needs_distance_below_collision_distance(tmp_path):
    env = make_env(tmp_path, n_uavs=2, apf=False)
    place(env, [[10.0, 10.0], [11.0, 10.0]], [math.pi / 2] * 2)
    close(agent_rewards(step(env, [0, 0]))[0], [-1.0, -1.0])  # exactly 1.0 apart
    env2 = make_env(tmp_path, n_uavs=2, apf=False, collision_distance=1.5, a_col=2.0, r_col=3.0)
    place(env2, [[10.0, 10.0], [11.0, 10.0]], [math.pi / 2] * 2)
    close(agent_rewards(step(env2, [0, 0]))[0], [-7.0, -7.0])


# -- per-episode statistics --------------------------------------------------------------
def test_episode_statistics(tmp_path):
    targets = ((True, 25.0, 25.0), (True, 2.0, 36.0))
    env = make_env(tmp_path, targets=targets, n_uavs=3, apf=False, t_limit=3)
    # UAVs 0 and 1 fly north 0.5 apart (collide every step); UAV 2 leaves the map westwards
    # and finds T1 at step 1 from (-0.5, 30): d = sqrt(6.25 + 36) = 6.5.
    place(env, [[10.0, 10.0], [10.5, 10.0], [0.5, 30.0]], [math.pi / 2, math.pi / 2, math.pi])
    expected = [
        # rewards, targets_found, out_of_bounds_steps, collisions, episode_reward
        ([-51.0, -51.0, 100.0 - 31.0], 1, 1, 2, -33.0),
        ([-51.0, -51.0, -31.0], 1, 2, 4, -166.0),
        ([-51.0, -51.0, -31.0], 1, 3, 6, -299.0),
    ]
    for k, (rewards, found, oob, col, total) in enumerate(expected, start=1):
        out = step(env, [0, 0, 0])
        close(agent_rewards(out)[0], rewards)
        stats = out["stats"]
        assert stats["targets_found"].item() == found
        assert stats["out_of_bounds_steps"].item() == oob
        assert stats["collisions"].item() == col
        assert stats["episode_length"].item() == k
        assert stats["episode_reward"].item() == pytest.approx(total)
        assert stats["targets_found"].dtype == torch.int64
    assert out["truncated"].item()
    fresh = env.reset()["stats"]
    for key in ("targets_found", "out_of_bounds_steps", "collisions", "episode_length"):
        assert fresh[key].item() == 0
    assert fresh["episode_reward"].item() == 0.0


def test_episode_statistics_over_a_rollout_with_auto_reset():
    env = UAVSearchEnv(num_envs=3, n_uavs=3, spawn="random", t_limit=7, seed=11)
    env.set_seed(11)
    td = env.rollout(30, break_when_any_done=False)
    nxt = td["next"]
    for b in range(3):
        start = 0
        for t in range(30):
            assert nxt["stats", "episode_length"][b, t].item() == t - start + 1
            rewards = nxt["reward"][b, start : t + 1, 0].sum()
            assert nxt["stats", "episode_reward"][b, t].item() == pytest.approx(
                rewards.item(), abs=1e-3
            )
            found = nxt["state"][b, t, 4 * 3 :].view(-1, 3)[:, 2].sum()
            assert nxt["stats", "targets_found"][b, t].item() == int(found.item())
            if nxt["done"][b, t].item():
                start = t + 1
        assert start > 0  # at least one episode ended


# -- resets ------------------------------------------------------------------------------
def test_partial_reset_changes_only_masked_rows(tmp_path):
    env = UAVSearchEnv(num_envs=3, n_uavs=4, spawn="random", seed=5)
    env.reset()
    gen = torch.Generator().manual_seed(0)
    for _ in range(4):
        out = step(env, torch.randint(0, 3, (3, 4), generator=gen))
    assert not out["done"].any()
    before = {k: v.clone() for k, v in env.world.items()}
    td = step_mdp(TensorDict({"next": out}, batch_size=(3,)))
    td["_reset"] = torch.tensor([[False], [True], [False]])
    td = env.reset(td)
    assert not td["done"].any() and not td["terminated"].any() and not td["truncated"].any()
    for key, value in env.world.items():
        for row in (0, 2):
            assert torch.equal(value[row], before[key][row]), key
    for row in (0, 2):
        assert torch.equal(td["agents", "observation"][row], out["agents", "observation"][row])
        assert torch.equal(td["state"][row], out["state"][row])
    # Every row of the returned observation is the observation of the world now.
    current = env.set_world()
    assert torch.equal(td["agents", "observation"], current["agents", "observation"])
    assert torch.equal(td["state"], current["state"])
    assert env.world["t"][1].item() == 0
    assert not env.world["found"][1].any()
    assert env.world["out_of_bounds_steps"][1].item() == 0
    assert env.world["collisions"][1].item() == 0
    assert env.world["episode_reward"][1].item() == 0.0
    assert not torch.equal(env.world["positions"][1], before["positions"][1])
    assert td["stats", "episode_length"][:, 0].tolist() == [4, 0, 4]


def test_partial_reset_corner_row_is_back_at_the_corner_layout():
    env = UAVSearchEnv(num_envs=2, n_uavs=3, seed=0)
    env.reset()
    for _ in range(3):
        step(env, [1, 2, 0])
    env.reset(TensorDict({"_reset": torch.tensor([[True], [False]])}, batch_size=(2,)))
    close(env.world["positions"][0], [[2.0, 2.0], [6.0, 2.0], [10.0, 2.0]])
    close(env.world["yaw"][0], [math.pi / 4] * 3)
    assert env.world["t"].tolist() == [0, 3]


def test_step_and_maybe_reset_resets_only_finished_rows(tmp_path):
    env = make_env(tmp_path, targets=((True, 25.0, 25.0),), num_envs=2, n_uavs=1)
    td = env.set_world(
        positions=torch.tensor([[[19.0, 25.0]], [[5.0, 5.0]]]), yaw=torch.tensor([[0.0], [0.0]])
    )
    td["agents", "action"] = torch.zeros(2, 1, dtype=torch.int64)
    out, nxt = env.step_and_maybe_reset(td)
    assert out["next", "done"][:, 0].tolist() == [True, False]
    assert env.world["t"].tolist() == [0, 1]
    assert not env.world["found"][0].any()
    close(env.world["positions"][0], [[2.0, 2.0]])  # corner spawn again
    close(env.world["positions"][1], [[6.0, 5.0]])
    assert nxt["stats", "episode_length"][:, 0].tolist() == [0, 1]


# -- targets -----------------------------------------------------------------------------
def test_default_targets_file_is_table_3():
    positions, determinate = EnvConfig().load_targets()
    assert positions.shape == (15, 2)
    assert positions[0].tolist() == [40.0, 40.0]
    assert positions[6].tolist() == [45.0, 44.0]
    assert positions[14].tolist() == [33.0, 33.5]
    assert determinate.tolist() == [
        *(False, True, False, False, True, False, True, True),
        *(False, False, True, False, False, True, False),
    ]


def test_determinate_exact_and_indeterminate_jittered_and_clipped(tmp_path):
    targets = ((True, 12.5, 7.25), (False, 25.0, 25.0), (False, 0.5, 49.5), (True, 50.0, 0.0))
    env = make_env(tmp_path, targets=targets, num_envs=400, n_uavs=1, target_jitter=2.0)
    for _ in range(2):
        env.reset()
        t = env.world["targets"]
        assert (t[:, 0] == torch.tensor([12.5, 7.25])).all()
        assert (t[:, 3] == torch.tensor([50.0, 0.0])).all()
        middle = t[:, 1]
        assert ((middle >= 23.0) & (middle <= 27.0)).all()
        assert middle.min() < 23.5 and middle.max() > 26.5  # really spread over +-2
        corner = t[:, 2]
        assert ((corner[:, 0] >= 0.0) & (corner[:, 0] <= 2.5)).all()
        assert ((corner[:, 1] >= 47.5) & (corner[:, 1] <= 50.0)).all()
        assert (corner[:, 0] == 0.0).any() and (corner[:, 1] == 50.0).any()  # clipped
        assert (corner[:, 0] > 0.0).any() and (corner[:, 1] < 50.0).any()
    first = env.world["targets"].clone()
    env.reset()
    assert not torch.equal(env.world["targets"][:, 1], first[:, 1])  # redrawn at reset


def test_targets_are_static_within_an_episode(tmp_path):
    env = make_env(tmp_path, targets=((False, 25.0, 25.0), (True, 5.0, 5.0)), n_uavs=2)
    env.reset()
    start = env.world["targets"].clone()
    for _ in range(5):
        step(env, [1, 2])
    assert torch.equal(env.world["targets"], start)


def test_zero_jitter_keeps_indeterminate_targets_in_place(tmp_path):
    env = make_env(tmp_path, targets=((False, 25.0, 25.0),), num_envs=5, target_jitter=0.0)
    env.reset()
    assert (env.world["targets"] == torch.tensor([25.0, 25.0])).all()


def test_target_speed_moves_each_target_by_exactly_that_step(tmp_path):
    targets = ((True, 25.0, 25.0), (False, 10.0, 40.0), (True, 0.0, 0.0))
    env = make_env(tmp_path, targets=targets, num_envs=3, n_uavs=1, target_speed=0.7)
    env.reset()
    place(env, [[48.0, 48.0]], [0.0])
    prev = env.world["targets"].clone()
    for _ in range(10):
        step(env, torch.ones(3, 1, dtype=torch.int64))
        now = env.world["targets"]
        moved = torch.linalg.vector_norm(now - prev, dim=-1)
        close(moved[:, :2], [[0.7, 0.7]] * 3)  # interior targets: exactly 0.7
        assert (moved[:, 2] <= 0.7 + 1e-6).all()  # the corner one is clipped
        assert ((now >= 0.0) & (now <= 50.0)).all()
        prev = now.clone()
    assert not torch.equal(env.world["targets"][0], env.world["targets"][1])


@pytest.mark.parametrize("m", [1, 3])
def test_custom_targets_file_with_m_targets(tmp_path, m):
    targets = [(True, 30.0, 30.0), (True, 30.0, 34.0), (True, 5.0, 45.0)][:m]
    env = make_env(tmp_path, targets=targets, num_envs=2, n_uavs=2, obs="team")
    assert env.n_targets == m
    check_env_specs(env, seed=0)
    td = env.rollout(10, break_when_any_done=False)
    assert td["next", "agents", "observation"].shape == (2, 10, 2, 10 + m)
    assert td["next", "state"].shape == (2, 10, 8 + 3 * m)
    # c/m with this m: UAV 0 at (30, 32) sees the first min(m, 2) targets.
    obs = place(env, [[29.0, 32.0], [5.0, 5.0]], [0.0, 0.0])["agents", "observation"]
    close(obs[0, 0, 4], min(m, 2) / m)
    out = step(env, [0, 0])
    assert env.world["found"][0].tolist() == [True, True, False][:m]
    assert out["terminated"][0].item() is (m == 1)


# -- configuration errors ----------------------------------------------------------------
def _bad_file(tmp_path, text):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    return str(path)


BAD_CONFIGS = {
    "n_uavs=0": (lambda p: {"n_uavs": 0}, r"n_uavs"),
    "n_uavs=-3": (lambda p: {"n_uavs": -3}, r"n_uavs"),
    "negative sensor_range": (lambda p: {"sensor_range": -1.0}, r"sensor_range"),
    "zero sensor_range": (lambda p: {"sensor_range": 0.0}, r"sensor_range"),
    "negative rho0": (lambda p: {"rho0": -0.5}, r"rho0"),
    "negative collision_distance": (lambda p: {"collision_distance": -1.0}, "collision_distance"),
    "negative target_jitter": (lambda p: {"target_jitter": -2.0}, r"target_jitter"),
    "zero t_limit": (lambda p: {"t_limit": 0}, r"t_limit"),
    "unknown spawn": (lambda p: {"spawn": "diagonal"}, r"spawn.*corner.*edge.*random"),
    "unknown obs": (lambda p: {"obs": "global"}, r"obs.*paper.*local.*team"),
    "missing targets file": (
        lambda p: {"targets_file": str(p / "nope.csv")},
        r"targets_file.*nope\.csv",
    ),
    "malformed header": (
        lambda p: {"targets_file": _bad_file(p, "id,x,y,determinate\n1,10,10,true\n")},
        r"targets_file.*header.*id,determinate,x,y",
    ),
    "bad determinate value": (
        lambda p: {"targets_file": _bad_file(p, "id,determinate,x,y\n1,maybe,10,10\n")},
        r"targets_file.*line 2.*determinate",
    ),
    "non-numeric x": (
        lambda p: {"targets_file": _bad_file(p, "id,determinate,x,y\n1,true,ten,10\n")},
        r"targets_file.*line 2.*x and y",
    ),
    "wrong column count": (
        lambda p: {"targets_file": _bad_file(p, "id,determinate,x,y\n1,true,10\n")},
        r"targets_file.*line 2.*4 columns",
    ),
    "no targets": (
        lambda p: {"targets_file": _bad_file(p, "id,determinate,x,y\n")},
        r"targets_file.*at least one",
    ),
    "target outside the map": (
        lambda p: {
            "targets_file": _bad_file(p, "id,determinate,x,y\n1,true,10,10\n2,false,60,5\n")
        },
        r"targets_file.*line 3.*outside the map",
    ),
    "target outside a smaller map": (
        lambda p: {
            "targets_file": _bad_file(p, "id,determinate,x,y\n1,true,10,30\n"),
            "height": 20.0,
        },
        r"targets_file.*outside the map",
    ),
    "corner spawn with 145 UAVs": (
        lambda p: {"n_uavs": 145},
        r"spawn='corner'.*144.*spawn='random'",
    ),
    "random spawn impossible, 400 UAVs": (
        lambda p: {"n_uavs": 400, "spawn": "random", "rho0": 3.0},
        r"spawn='random'.*n_uavs=400.*rho0",
    ),
    # passes the area bound (9 * pi * 1.5^2 < 9^2) but the best 9 points in a 6 x 6 square
    # are exactly 3 apart, not more: only the bounded rejection sampling can tell.
    "random spawn impossible, 9 UAVs on 6 x 6": (
        lambda p: {
            "n_uavs": 9,
            "spawn": "random",
            "width": 6.0,
            "height": 6.0,
            "targets_file": _bad_file(p, "id,determinate,x,y\n1,true,3,3\n"),
        },
        r"spawn='random'.*n_uavs=9.*rho0",
    ),
    "unknown keyword": (lambda p: {"n_uav": 3}, r"n_uav.*allowed"),
}


@pytest.mark.parametrize("case", list(BAD_CONFIGS))
def test_bad_config_raises_config_error_naming_the_field(tmp_path, case):
    kwargs, pattern = BAD_CONFIGS[case]
    with pytest.raises(ConfigError, match=pattern):
        UAVSearchEnv(**kwargs(tmp_path))


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)


def test_corner_spawn_fits_exactly_144_uavs_inside_the_map():
    env = UAVSearchEnv(n_uavs=144)
    p = env.world["positions"][0]
    assert p.min().item() == 2.0 and p.max().item() == 46.0
    assert len({tuple(xy) for xy in p.tolist()}) == 144


@pytest.mark.parametrize(
    ("width", "height", "capacity"), [(50.0, 50.0, 144), (30.0, 30.0, 7), (50.0, 20.0, 60)]
)
def test_corner_capacity_on_other_maps(tmp_path, width, height, capacity):
    # Grid points 2 + 4k strictly inside the map; the layout wraps after 12 columns.
    targets = ((True, 1.0, 1.0),)
    env = make_env(tmp_path, targets=targets, n_uavs=capacity, width=width, height=height)
    p = env.world["positions"][0]
    assert (p < torch.tensor([width, height])).all()
    with pytest.raises(ConfigError, match=rf"spawn='corner' fits at most {capacity} UAVs"):
        make_env(tmp_path, targets=targets, n_uavs=capacity + 1, width=width, height=height)


def test_random_spawn_respects_rho0_and_the_map():
    env = UAVSearchEnv(num_envs=16, n_uavs=40, spawn="random", seed=1)
    env.reset()
    p = env.world["positions"]
    assert ((p >= 0.0) & (p <= 50.0)).all()
    d = torch.cdist(p.double(), p.double())
    d = d + torch.eye(40, dtype=torch.float64) * 1e9
    assert (d > 3.0).all()
    assert in_yaw_range(env.world["yaw"])
    assert env.world["yaw"].std() > 1.0  # yaw is spread, not constant


def test_edge_spawn_layout():
    env = UAVSearchEnv(n_uavs=4, spawn="edge")
    close(env.world["positions"][0], [[10.0, 2.0], [20.0, 2.0], [30.0, 2.0], [40.0, 2.0]])
    close(env.world["yaw"][0], [math.pi / 2] * 4)


def test_corner_spawn_layout():
    env = UAVSearchEnv(n_uavs=14)
    p = env.world["positions"][0]
    close(p[:3], [[2.0, 2.0], [6.0, 2.0], [10.0, 2.0]])
    close(p[11:], [[46.0, 2.0], [2.0, 6.0], [6.0, 6.0]])
    close(env.world["yaw"][0], [math.pi / 4] * 14)


# -- seeding -----------------------------------------------------------------------------
def _trajectory(env, steps=60, action_seed=123):
    gen = torch.Generator().manual_seed(action_seed)
    td = env.reset()
    frames = []
    for _ in range(steps):
        td["agents", "action"] = torch.randint(0, 3, (env.batch_size[0], env.n_uavs), generator=gen)
        out, td = env.step_and_maybe_reset(td)
        frames.append(out.clone())
    return torch.stack(frames, dim=1)


def _config(**kwargs):
    return {"num_envs": 4, "n_uavs": 4, "spawn": "random", "t_limit": 20, **kwargs}


def test_same_seed_gives_bit_identical_trajectories():
    a = _trajectory(UAVSearchEnv(seed=7, **_config()))
    b = _trajectory(UAVSearchEnv(seed=7, **_config()))
    assert a["next", "done"].sum() >= 8  # episodes ended and were reset inside the run
    assert (a == b).all()
    for key in a.keys(include_nested=True, leaves_only=True):
        assert torch.equal(a[key], b[key]), key


def test_same_seed_with_target_walk_is_bit_identical():
    a = _trajectory(UAVSearchEnv(seed=7, **_config(target_speed=0.5)), steps=30)
    b = _trajectory(UAVSearchEnv(seed=7, **_config(target_speed=0.5)), steps=30)
    assert (a == b).all()


def test_different_seeds_differ():
    a = _trajectory(UAVSearchEnv(seed=7, **_config()), steps=5)
    b = _trajectory(UAVSearchEnv(seed=8, **_config()), steps=5)
    assert not torch.equal(a["next", "state"], b["next", "state"])
    assert not torch.equal(a["agents", "observation"][:, 0], b["agents", "observation"][:, 0])


def test_set_seed_reproduces_regardless_of_history():
    a = UAVSearchEnv(seed=1, **_config())
    b = UAVSearchEnv(seed=2, **_config())
    _trajectory(b, steps=13)  # different history
    a.set_seed(99)
    b.set_seed(99)
    ta, tb = _trajectory(a, steps=25), _trajectory(b, steps=25)
    assert (ta == tb).all()


def test_global_torch_seed_governs_an_unseeded_env():
    torch.manual_seed(3)
    a = _trajectory(UAVSearchEnv(**_config()), steps=10)
    torch.manual_seed(3)
    b = _trajectory(UAVSearchEnv(**_config()), steps=10)
    assert (a == b).all()


# -- batch independence ------------------------------------------------------------------
def test_every_batch_row_matches_a_single_env_from_the_same_state():
    B, n, steps = 5, 6, 60
    config = {"n_uavs": n, "spawn": "random", "t_limit": 100}
    batched = UAVSearchEnv(num_envs=B, seed=21, **config)
    batched.reset()
    positions = batched.world["positions"].clone()
    # Crowd rows 0 and 3 so the potential field (and coincident UAVs) come into play.
    positions[0] = torch.tensor([[20, 20], [21, 20], [20, 21], [22, 22], [20, 20], [30, 30.0]])
    # Row 3: a line 1.5 apart near the top edge, pairs flying head-on (collisions, leaving).
    positions[3] = torch.tensor([[1, 48], [2.5, 48], [4, 48], [5.5, 48], [7, 48], [8.5, 48.0]])
    yaw = batched.world["yaw"].clone()
    yaw[3] = torch.tensor([0.0, math.pi, 0.0, math.pi, 0.0, math.pi])
    batched.set_world(positions=positions, yaw=yaw)
    start = {k: v.clone() for k, v in batched.world.items()}
    singles = []
    for b in range(B):
        env = UAVSearchEnv(num_envs=1, seed=1000 + b, **config)
        env.set_world(**{k: v[b : b + 1] for k, v in start.items()})
        singles.append(env)
    gen = torch.Generator().manual_seed(4)
    interactions = 0
    for _ in range(steps):
        actions = torch.randint(0, 3, (B, n), generator=gen)
        d = torch.cdist(batched.world["positions"], batched.world["positions"])
        interactions += int(((d <= 3.0).sum() - B * n).item())
        out = step(batched, actions)
        for b, env in enumerate(singles):
            single = step(env, actions[b : b + 1])
            for key in single.keys(include_nested=True, leaves_only=True):
                assert torch.equal(out[key][b : b + 1], single[key]), (b, key)
            for key, value in env.world.items():
                assert torch.equal(batched.world[key][b : b + 1], value), (b, key)
    # The run exercised what could couple rows: repulsion, collisions, leaving, finding.
    assert interactions > 0
    assert batched.world["collisions"].sum() > 0
    assert batched.world["out_of_bounds_steps"].sum() > 0
    assert batched.world["found"].any()
