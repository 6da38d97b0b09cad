"""Hand-computed cases of the realism axes (SPEC §8): sensor, communication, wind,
obstacles, and their validation. Expected numbers come from the rules of §8 worked out
here, never from the env's own helpers. Default weights: moving costs 1, a found target
pays 100, a UAV inside a disc pays a_obs * r_obs = 50.
"""

from __future__ import annotations

import math

import pytest
import torch

from envs import ConfigError, EnvConfig, UAVSearchEnv
from tests.test_env_dynamics import close, make_env, place, step

KEEP = 0


def binomial_bounds(p: float, trials: int, sigmas: float = 5.0) -> tuple[float, float]:
    spread = sigmas * math.sqrt(p * (1 - p) / trials)
    return p - spread, p + spread


def write_obstacles(path, rows, header="x,y,radius"):
    lines = [header, *(",".join(str(v) for v in row) for row in rows)]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


# -- §8.1 sensor ---------------------------------------------------------------------------
def test_a_detection_at_distance_d_has_probability_p_d_times_falloff(tmp_path):
    # UAV at (20, 25) heading +x moves to (21, 25); the target at (26, 25) is at d = 5 < 7.5.
    # p = 0.8 * (1 - 0.6 * 5 / 7.5) = 0.8 * 0.6 = 0.48, drawn independently per env.
    trials = 4000
    env = make_env(
        tmp_path,
        targets=((True, 26.0, 25.0),),
        n_uavs=1,
        num_envs=trials,
        detect_prob=0.8,
        detect_falloff=0.6,
    )
    place(env, [[20.0, 25.0]], [0.0])
    out = step(env, [KEEP])
    found = out["stats", "targets_found"].flatten().double()
    low, high = binomial_bounds(0.48, trials)
    assert low < found.mean().item() < high
    # The count is the detection (no phantoms); finding the only target pays 100 plus the
    # all-found bonus 100 (n = 1), minus the move cost 1.
    close(out["agents", "observation"][:, 0, 4], found.tolist())
    close(out["agents", "reward"][:, 0, 0], (found * 200 - 1).tolist())


def test_credit_goes_only_to_the_uavs_that_detected(tmp_path):
    # Two UAVs both in range of one target with p_d = 0.5: among the envs where exactly one
    # detected, that one gets all 100; where both did, 50 each. Finding it (the only one)
    # also pays each UAV half the all-found bonus, 50, and moving costs 1.
    env = make_env(
        tmp_path,
        targets=((True, 25.0, 25.0),),
        n_uavs=2,
        num_envs=2000,
        detect_prob=0.5,
        apf=False,
    )
    place(env, [[19.0, 23.0], [19.0, 27.0]], [0.0, 0.0])
    out = step(env, [KEEP, KEEP])
    seen = out["agents", "observation"][:, :, 4] > 0.5  # [B, 2]: c/m with m = 1
    found = out["stats", "targets_found"].double()  # [B, 1]
    reward = out["agents", "reward"][..., 0] + 1 - 50 * found
    both = seen.all(-1)
    one = seen.sum(-1) == 1
    close(reward[both], torch.full((int(both.sum()), 2), 50.0).tolist())
    close(reward[one].sum(-1), torch.full((int(one.sum()),), 100.0).tolist())
    close(reward[one][~seen[one]], torch.zeros(int(one.sum())).tolist())
    low, high = binomial_bounds(0.75, 2000)  # some UAV detects: 1 - 0.5^2
    assert low < (both | one).double().mean().item() < high


def test_a_phantom_count_finds_nothing(tmp_path):
    # No target within range: the count is the phantom alone (p_f = 0.3), nothing is found
    # and the reward is the move cost only.
    trials = 4000
    env = make_env(
        tmp_path,
        targets=((True, 45.0, 45.0),),
        n_uavs=1,
        num_envs=trials,
        false_alarm_prob=0.3,
    )
    place(env, [[5.0, 5.0]], [0.0])
    out = step(env, [KEEP])
    count = out["agents", "observation"][:, 0, 4]  # c / m with m = 1
    assert set(count.unique().tolist()) <= {0.0, 1.0}
    low, high = binomial_bounds(0.3, trials)
    assert low < count.double().mean().item() < high
    assert out["stats", "targets_found"].sum().item() == 0
    close(out["agents", "reward"][:, 0, 0], [-1.0] * trials)


def test_a_phantom_adds_to_real_detections(tmp_path):
    # Both targets in range and always detected (p_d = 1): c is 2 or 3, so c/m in {1, 1.5}.
    env = make_env(
        tmp_path,
        targets=((True, 22.0, 25.0), (True, 23.0, 25.0)),
        n_uavs=1,
        num_envs=500,
        false_alarm_prob=0.5,
    )
    place(env, [[20.0, 25.0]], [0.0])
    count = step(env, [KEEP])["agents", "observation"][:, 0, 4]
    assert set(count.unique().tolist()) == {1.0, 1.5}


# -- §8.2 communication --------------------------------------------------------------------
def teammate_block(obs: torch.Tensor) -> torch.Tensor:
    """UAV 0's block about UAV 1 with n = 2: [x/w, y/h, cos, sin, c/m, received]."""
    return obs[..., 0, 5:11]


@pytest.mark.parametrize(("gap", "received"), [(9.999, 1.0), (10.001, 0.0)])
def test_a_teammate_just_inside_or_outside_comm_range(tmp_path, gap, received):
    env = make_env(tmp_path, n_uavs=2, comm_range=10.0)
    obs = place(env, [[10.0, 10.0], [10.0, 10.0 + gap]], [0.0, math.pi / 2])
    assert env.obs_dim == 5 + 6 * 1
    block = teammate_block(obs["agents", "observation"])[0]
    # UAV 1's reading: (10/50, (10 + gap)/50, cos, sin, c/m); the target (25, 25) is out of range.
    expected = [0.2, (10.0 + gap) / 50, 0.0, 1.0, 0.0, 1.0] if received else [0.0] * 6
    close(block, expected)
    assert obs["agents", "observation"][0, 1, 10].item() == received  # symmetric


def test_a_reading_arrives_exactly_k_steps_late(tmp_path):
    k = 3
    env = make_env(tmp_path, n_uavs=2, comm_delay=k, apf=False)
    obs = place(env, [[10.0, 10.0], [30.0, 10.0]], [0.0, math.pi / 2])
    own_readings = [obs["agents", "observation"][0, 1, :5].clone()]
    blocks = [teammate_block(obs["agents", "observation"])[0].clone()]
    for _ in range(6):
        out = step(env, [KEEP, KEEP])
        own_readings.append(out["agents", "observation"][0, 1, :5].clone())
        blocks.append(teammate_block(out["agents", "observation"])[0].clone())
    for t, block in enumerate(blocks):
        if t < k:
            assert torch.equal(block, torch.zeros(6)), f"step {t}: nothing has arrived yet"
        else:
            assert torch.equal(block[:5], own_readings[t - k]), f"step {t}"
            assert block[5].item() == 1.0
    # UAV 1 climbs 1 per step from y = 10: at t = 5 UAV 0 sees y = 12 / 50.
    close(blocks[5][1], 12.0 / 50)


def test_range_is_judged_when_the_reading_was_made(tmp_path):
    # Delay 1, range 5: apart by 4 at t = 0, then UAV 1 flies away (6 after the step).
    env = make_env(tmp_path, n_uavs=2, comm_delay=1, comm_range=5.0, apf=False)
    place(env, [[10.0, 10.0], [14.0, 10.0]], [math.pi, 0.0])
    first = teammate_block(step(env, [KEEP, KEEP])["agents", "observation"])[0]
    assert first[5].item() == 1.0  # made at t = 0, in range then
    close(first[0], 14.0 / 50)
    second = teammate_block(step(env, [KEEP, KEEP])["agents", "observation"])[0]
    assert torch.equal(second, torch.zeros(6))  # made at t = 1, 6 apart


def test_a_partial_reset_empties_only_the_reset_rows_mailbox(tmp_path):
    env = make_env(tmp_path, n_uavs=2, num_envs=2, comm_delay=1, apf=False)
    place(env, [[10.0, 10.0], [14.0, 10.0]], [0.0, 0.0])
    step(env, [KEEP, KEEP])
    env.reset(env.full_done_spec.zero().update({"_reset": torch.tensor([[True], [False]])}))
    received = env.set_world()["agents", "observation"][:, 0, 10]  # every row, as they are
    assert received.tolist() == [0.0, 1.0]


def test_comms_with_team_observation_is_a_config_error():
    for field, value in (("comm_range", 10.0), ("comm_delay", 1)):
        with pytest.raises(ConfigError, match=field):
            EnvConfig.from_kwargs(obs="team", **{field: value})


# -- §8.3 wind -----------------------------------------------------------------------------
def test_a_displacement_under_a_fixed_wind(tmp_path):
    # Heading +x at speed 1 plus wind 0.5 towards 90 degrees: (10, 10) -> (11, 10.5).
    env = make_env(tmp_path, n_uavs=1, wind_speed=0.5, wind_direction=90.0)
    place(env, [[10.0, 10.0]], [0.0])
    out = step(env, [KEEP])
    close(env.world["positions"][0, 0], [11.0, 10.5])
    close(out["agents", "observation"][0, 0, :2], [11.0 / 50, 10.5 / 50])


def test_a_drawn_wind_has_the_speed_and_varies_per_episode(tmp_path):
    env = make_env(tmp_path, n_uavs=1, num_envs=64, wind_speed=0.3)
    env.reset()
    wind = env.world["wind"]
    close(torch.linalg.vector_norm(wind, dim=-1), [0.3] * 64)
    assert torch.unique(wind[:, 0]).numel() > 32


def test_gusts_are_normal_per_uav_and_axis(tmp_path):
    trials, gust = 4000, 0.2
    env = make_env(tmp_path, n_uavs=1, num_envs=trials, wind_gust=gust)
    place(env, [[10.0, 10.0]], [0.0])
    step(env, [KEEP])
    drift = env.world["positions"][:, 0].double() - torch.tensor([11.0, 10.0]).double()
    # The mean of N(0, s^2) over 4000 draws lies within 5 s / sqrt(4000); the std within 5%.
    assert drift.mean(0).abs().max().item() < 5 * gust / math.sqrt(trials)
    assert torch.allclose(drift.std(0), torch.full((2,), gust).double(), rtol=0.05)


# -- §8.4 obstacles ------------------------------------------------------------------------
def test_a_uav_inside_a_disc_pays_the_penalty(tmp_path):
    discs = write_obstacles(tmp_path / "discs.csv", [(30.0, 30.0, 3.0)])
    env = make_env(
        tmp_path, targets=((True, 45.0, 5.0),), n_uavs=2, obstacles_file=discs, apf=False
    )
    place(env, [[29.5, 30.0], [5.0, 45.0]], [0.0, 0.0])  # UAV 0 -> (30.5, 30): inside
    out = step(env, [KEEP, KEEP])
    close(out["agents", "reward"][0, :, 0], [-1.0 - 50.0, -1.0])
    assert out["stats", "obstacle_steps"].item() == 1
    out = step(env, [KEEP, KEEP])  # (31.5, 30): still inside
    assert out["stats", "obstacle_steps"].item() == 2


def test_repulsion_from_a_disc_edge(tmp_path):
    # Disc at (20, 20) radius 2. UAV at (23, 20) heading +y: edge distance 1 <= rho0, push
    # mu * v / max(1, d_min) = 0.8 along +x -> (23.8, 21). At (25.5, 20) the edge is 3.5 away.
    discs = write_obstacles(tmp_path / "discs.csv", [(20.0, 20.0, 2.0)])
    env = make_env(tmp_path, n_uavs=2, obstacles_file=discs, apf=True)
    place(env, [[23.0, 20.0], [20.0, 25.5]], [math.pi / 2, 0.0])
    step(env, [KEEP, KEEP])
    # UAV 1 at (20, 25.5): edge distance 3.5 > rho0, no push from the disc; the UAVs are
    # 6.18 apart (> rho0), so no push between them either.
    close(env.world["positions"][0], [[23.8, 21.0], [21.0, 25.5]])


def test_inside_a_disc_the_push_is_bounded_by_d_min(tmp_path):
    discs = write_obstacles(tmp_path / "discs.csv", [(20.0, 20.0, 2.0)])
    env = make_env(tmp_path, n_uavs=1, obstacles_file=discs)
    place(env, [[19.0, 20.0]], [math.pi / 2])  # 1 inside: d = 0 -> push 0.8 / 0.5 = 1.6 along -x
    step(env, [KEEP])
    close(env.world["positions"][0, 0], [17.4, 21.0])


def test_a_random_spawn_is_redrawn_out_of_every_disc(tmp_path):
    discs = write_obstacles(tmp_path / "discs.csv", [(25.0, 25.0, 20.0), (5.0, 45.0, 4.0)])
    env = make_env(tmp_path, n_uavs=3, num_envs=256, spawn="random", obstacles_file=discs)
    env.reset()
    positions = env.world["positions"]
    assert (torch.linalg.vector_norm(positions - torch.tensor([25.0, 25.0]), dim=-1) >= 20).all()
    assert (torch.linalg.vector_norm(positions - torch.tensor([5.0, 45.0]), dim=-1) >= 4).all()


def test_a_fixed_spawn_point_inside_a_disc_is_a_config_error(tmp_path):
    discs = write_obstacles(tmp_path / "discs.csv", [(6.0, 2.0, 1.0)])  # corner UAV 1
    with pytest.raises(ConfigError, match=r"obstacles_file.*UAV 1"):
        make_env(tmp_path, obstacles_file=discs)


@pytest.mark.parametrize(
    ("rows", "header", "match"),
    [
        ([(1.0, 2.0, 3.0)], "x,y,r", "header"),
        ([(1.0, 2.0)], "x,y,radius", "line 2: expected 3 columns"),
        ([(1.0, 2.0, 3.0), ("a", 2.0, 3.0)], "x,y,radius", "line 3: x, y and radius"),
        ([(1.0, 2.0, -1.0)], "x,y,radius", "line 2: radius must be >= 0"),
        ([(60.0, 2.0, 1.0)], "x,y,radius", "line 2: disc centre"),
        ([(1.0, 2.0, "nan")], "x,y,radius", "line 2: .* finite"),
        ([], "x,y,radius", "at least one disc"),
    ],
)
def test_an_obstacles_file_is_checked_row_by_row(tmp_path, rows, header, match):
    path = write_obstacles(tmp_path / "discs.csv", rows, header=header)
    with pytest.raises(ConfigError, match=f"obstacles_file .*{match}"):
        UAVSearchEnv(spawn="random", obstacles_file=path)


def test_a_missing_obstacles_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="obstacles_file"):
        UAVSearchEnv(spawn="random", obstacles_file=str(tmp_path / "none.csv"))


def test_the_shipped_obstacles_file_resolves_by_name():
    config = EnvConfig(obstacles_file="obstacles_search.csv")
    assert config.obstacles_path().is_file()
    env = UAVSearchEnv(spawn="random", obstacles_file="obstacles_search.csv")
    assert env.discs.shape == (5, 3)
    assert ((env.discs[:, 2] >= 3) & (env.discs[:, 2] <= 5)).all()


# -- validation ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("detect_prob", 0.0),
        ("detect_prob", 1.5),
        ("detect_falloff", 1.1),
        ("detect_falloff", -0.1),
        ("false_alarm_prob", 1.0),
        ("false_alarm_prob", -0.1),
        ("comm_range", -1.0),
        ("comm_range", math.inf),
        ("comm_delay", -1),
        ("comm_delay", 1.5),
        ("wind_speed", -0.1),
        ("wind_gust", math.nan),
        ("wind_direction", math.inf),
        ("wind_direction", "north"),
        ("obstacles_file", 3),
    ],
)
def test_every_realism_field_is_range_checked_and_named(field, value):
    with pytest.raises(ConfigError, match=field):
        EnvConfig.from_kwargs(**{field: value})


def test_the_edges_of_the_ranges_are_accepted():
    EnvConfig.from_kwargs(detect_prob=1.0, detect_falloff=1.0, false_alarm_prob=0.0)
    EnvConfig.from_kwargs(comm_range=0.0, comm_delay=0, wind_direction=-720.0)


# -- drawing (SPEC §8 in the renderer and the GIFs) ----------------------------------------
def test_the_map_draws_discs_wind_and_faded_teammates(tmp_path):
    import numpy as np

    from envs import UAVSearchParallelEnv
    from envs.render import OUT_OF_TOUCH_ALPHA, faded

    kwargs = {"spawn": "random", "comm_range": 5.0, "wind_speed": 0.3, "wind_direction": 0.0}
    plain = UAVSearchParallelEnv(seed=1, spawn="random", render_mode="rgb_array")
    env = UAVSearchParallelEnv(seed=1, obstacles_file="obstacles_search.csv", **kwargs)
    for view in (plain, env):
        view.reset()
    image, plain_image = env.render_frame(tmp_path / "frame.png"), plain.render_frame()
    assert image.shape == plain_image.shape and not np.array_equal(image, plain_image)
    colours = faded(np.ones((3, 4)), np.array([True, False, True]))
    assert colours[:, 3].tolist() == [OUT_OF_TOUCH_ALPHA, 1.0, OUT_OF_TOUCH_ALPHA]


def test_a_gif_trace_knows_who_was_out_of_touch():
    from envs.animation import SearchAnimation, trace_from_states
    from envs.realism import out_of_touch

    env = UAVSearchEnv(num_envs=1, seed=0, spawn="random", comm_range=5.0, n_uavs=2, apf=False)
    place(env, [[10.0, 10.0], [12.0, 10.0]], [math.pi, 0.0])  # 2 apart, flying apart
    states, observations = (
        [env.set_world()["state"][0]],
        [env.set_world()["agents", "observation"][0]],
    )
    for _ in range(3):
        out = step(env, [KEEP, KEEP])
        states.append(out["state"][0])
        observations.append(out["agents", "observation"][0])
    trace = trace_from_states(torch.stack(states), env.config, torch.stack(observations))
    # 2 apart at t = 0, then 4, 6 and 8: in touch twice, then out of range of each other.
    assert trace.out_of_touch.tolist() == [[False, False]] * 2 + [[True, True]] * 2
    assert out_of_touch(torch.stack(observations), env.config).shape == (4, 2)
    frame = SearchAnimation([(trace, "comms")], env.config).frame(3)
    assert frame.ndim == 3 and frame.dtype.name == "uint8"


def test_the_obstacles_file_is_part_of_a_runs_identity(tmp_path):
    from conf.run_identity import file_digest, input_digests
    from tests.conftest import compose_config

    shipped = compose_config("env=obstacles")
    digests = input_digests(shipped.input_files())
    assert digests == {"env.obstacles_file": file_digest(shipped.env.obstacles_path())}
    assert input_digests(compose_config("env=search").input_files()) == {}
    # The same path with other contents is another experiment.
    path = write_obstacles(tmp_path / "discs.csv", [(30.0, 30.0, 3.0)])
    first = input_digests(
        compose_config("env=obstacles", f"env.obstacles_file={path}").input_files()
    )
    write_obstacles(tmp_path / "discs.csv", [(30.0, 30.0, 4.0)])
    again = input_digests(
        compose_config("env=obstacles", f"env.obstacles_file={path}").input_files()
    )
    assert first != again
