"""Property tests of `UAVSearchEnv` (SPEC §2) with hypothesis.

Random configurations (1..8 UAVs, 1..5 targets, every spawn mode, target layout and
preset, random reward weights) and random action sequences, with auto-resets inside the run. Every
step is checked against the rules of SPEC §2 recomputed here in float64 numpy.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from torchrl.envs.utils import step_mdp

from envs import UAVSearchEnv
from envs.config import LAYOUTS, OBS_PRESETS, SPAWN_MODES

SETTINGS = settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
PI32 = float(torch.tensor(math.pi, dtype=torch.float32))
YAW_DELTAS = np.array([0.0, math.pi / 18, -math.pi / 18])
MARGIN = 1e-4  # distances this close to a threshold are ambiguous in float32: not checked
WEIGHTS = ("a_t", "a_out", "a_move", "a_col", "r_t", "r_all", "r_move", "r_out", "r_col")

_counter = itertools.count()


@pytest.fixture(scope="module")
def target_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("targets")


@st.composite
def scenarios(draw, max_steps=40):
    n = draw(st.integers(1, 8))
    num_envs = draw(st.integers(1, 3))
    m = draw(st.integers(1, 5))
    layout = draw(st.sampled_from(LAYOUTS))
    # A shifted layout must fit inside [1, 49]^2 after some translation: a span <= 48 does.
    coordinate = st.floats(0.0, 48.0 if layout == "shifted" else 50.0, allow_nan=False)
    targets = [(draw(st.booleans()), draw(coordinate), draw(coordinate)) for _ in range(m)]
    config = {
        "layout": layout,
        "n_uavs": n,
        "spawn": draw(st.sampled_from(SPAWN_MODES)),
        "obs": draw(st.sampled_from(OBS_PRESETS)),
        "agent_id": draw(st.booleans()),
        "t_limit": draw(st.integers(1, 25)),
        "sensor_range": draw(st.sampled_from([7.5, 3.0, 15.0])),
        "apf": draw(st.booleans()),
        "target_speed": draw(st.sampled_from([0.0, 0.0, 0.8])),
        "collision_distance": draw(st.sampled_from([1.0, 2.5])),
        "speed": draw(st.sampled_from([1.0, 1.0, 1.5])),
    }
    for name in WEIGHTS:
        config[name] = draw(st.floats(0.0, 20.0, allow_nan=False))
    steps = draw(st.integers(1, max_steps))
    flat = st.lists(st.integers(0, 2), min_size=num_envs * n, max_size=num_envs * n)
    constant = st.integers(0, 2).map(lambda a: [a] * (num_envs * n))  # straight or circling
    actions = draw(st.lists(st.one_of(flat, constant), min_size=steps, max_size=steps))
    actions = torch.tensor(actions, dtype=torch.int64).view(steps, num_envs, n)
    seed = draw(st.integers(0, 2**31 - 1))
    start = draw(st.one_of(st.none(), starts(n)))  # None: the spawn mode's own start
    return num_envs, config, targets, actions, seed, start


def starts(n):
    """Any UAV positions and yaws: clustered, coincident, far outside the map."""
    point = st.one_of(
        st.sampled_from([(20.0, 20.0), (20.0, 20.25), (20.5, 20.0), (0.0, 0.0), (50.0, 50.0)]),
        st.tuples(st.floats(15.0, 25.0), st.floats(15.0, 25.0)),
        st.tuples(st.floats(-100.0, 150.0), st.floats(-100.0, 150.0)),
    )
    cluster = st.tuples(st.floats(19.0, 21.0), st.floats(19.0, 21.0))  # all within rho0
    positions = st.one_of(
        st.lists(point, min_size=n, max_size=n), st.lists(cluster, min_size=n, max_size=n)
    )
    yaw = st.lists(st.floats(-50.0, 50.0), min_size=n, max_size=n)
    return st.tuples(positions, yaw)


def build(target_dir, num_envs, config, targets, seed):
    path = target_dir / f"targets_{next(_counter)}.csv"
    rows = [f"{i + 1},{str(d).lower()},{x!r},{y!r}" for i, (d, x, y) in enumerate(targets)]
    path.write_text("id,determinate,x,y\n" + "\n".join(rows) + "\n")
    return UAVSearchEnv(num_envs=num_envs, seed=seed, targets_file=str(path), **config)


def run(env, actions, start=None):
    """Yield (world before, step output, world after, reset flags of the previous step).

    Also checks that a row's world carries over unchanged from one step to the next
    unless that row was done (and so reset), and that a reset row starts afresh.
    """
    td = env.reset()
    if start is not None:
        td = env.set_world(positions=torch.tensor(start[0]), yaw=torch.tensor(start[1]))
    was_reset = torch.ones(env.batch_size[0], dtype=torch.bool)
    previous = None
    for action in actions:
        before = {k: v.clone() for k, v in env.world.items()}
        if previous is not None:
            for key, value in before.items():
                assert torch.equal(value[~was_reset], previous[key][~was_reset]), key
            check_fresh_rows(env, before, was_reset)
        td["agents", "action"] = action
        full = env.step(td)
        after = {k: v.clone() for k, v in env.world.items()}
        yield before, full["next"], after, was_reset
        was_reset = full["next", "done"][:, 0].clone()
        previous = after
        td = env.maybe_reset(step_mdp(full))


def check_fresh_rows(env, world, rows):
    """Rows just reset: t and statistics zero, nothing found, the spawn and layout rules."""
    if not rows.any():
        return
    cfg = env.config
    for key in ("t", "out_of_bounds_steps", "collisions", "episode_reward"):
        assert (world[key][rows] == 0).all(), key
    assert not world["found"][rows].any()
    targets = world["targets"][rows]
    assert ((targets >= 0) & (targets <= torch.tensor([cfg.width, cfg.height]))).all()
    det, listed = env.determinate, env.listed_targets
    if cfg.layout != "uniform":
        if cfg.layout == "shifted":  # one offset per row, recovered from a determinate target
            if not det.any():
                return
            shift = targets[:, det][:, :1] - listed[det][:1]
            listed = listed + shift  # [rows, m, 2]
            window = torch.tensor([cfg.width - 1.0, cfg.height - 1.0])
            assert ((listed >= 1.0 - 1e-4) & (listed <= window + 1e-4)).all()
        torch.testing.assert_close(
            targets[:, det], listed[..., det, :].expand_as(targets[:, det]), atol=1e-4, rtol=0
        )
        if cfg.layout == "fixed":
            assert (targets[:, det] == listed[det]).all()
        offset = (targets[:, ~det] - listed[..., ~det, :]).abs()
        assert (offset <= cfg.target_jitter + 1e-4).all()
    p, yaw, n = world["positions"][rows], world["yaw"][rows], env.n_uavs
    i = torch.arange(n, dtype=torch.float32)
    if cfg.spawn == "corner":
        grid = torch.stack((2 + 4 * (i % 12), 2 + 4 * (i // 12)), dim=-1)
        assert torch.equal(p, grid.expand_as(p))
        torch.testing.assert_close(yaw, torch.full_like(yaw, math.pi / 4))
    elif cfg.spawn == "edge":
        line = torch.stack((cfg.width * (i + 1) / (n + 1), torch.full_like(i, 2.0)), dim=-1)
        torch.testing.assert_close(p, line.expand_as(p))
        torch.testing.assert_close(yaw, torch.full_like(yaw, math.pi / 2))
    else:
        assert ((p >= 0) & (p <= torch.tensor([cfg.width, cfg.height]))).all()
        d = np.linalg.norm(as_np(p)[:, :, None] - as_np(p)[:, None], axis=-1)
        assert (d[:, ~np.eye(n, dtype=bool)] > cfg.rho0).all()
        assert ((yaw.double() > -math.pi) & (yaw.double() <= PI32)).all()


def as_np(tensor):
    return tensor.detach().to(torch.float64).numpy()


# -- the rules of SPEC §2, recomputed in float64 -----------------------------------------
def expected_rewards(config, n, before, after):
    """Per-UAV reward [B, n] by SPEC §2.4, or None where a distance is too close to call."""
    p, t = as_np(after["positions"]), as_np(after["targets"])
    found_before = before["found"].numpy()
    d_target = np.linalg.norm(p[:, :, None, :] - t[:, None, :, :], axis=-1)  # [B, n, m]
    d_uav = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=-1)  # [B, n, n]
    if (np.abs(d_target - config["sensor_range"]) < MARGIN).any():
        return None
    if (np.abs(d_uav - config["collision_distance"]) < MARGIN).any():
        return None
    in_range = d_target < config["sensor_range"]
    newly = in_range.any(axis=1) & ~found_before  # [B, m]
    found_after = found_before | newly
    finders = in_range & newly[:, None, :]
    share = finders / np.maximum(finders.sum(axis=1, keepdims=True), 1)
    credit = share.sum(axis=2)  # [B, n]
    all_now = (newly.any(axis=1) & found_after.all(axis=1)).astype(float)[:, None]
    w, h = config.get("width", 50.0), config.get("height", 50.0)
    outside = (p[..., 0] < 0) | (p[..., 0] > w) | (p[..., 1] < 0) | (p[..., 1] > h)
    close = (d_uav < config["collision_distance"]) & ~np.eye(n, dtype=bool)
    colliding = close.any(axis=2)
    c = config
    reward = (
        c["a_t"] * (c["r_t"] * credit + c["r_all"] * all_now / n)
        - c["a_move"] * c["r_move"]
        - c["a_out"] * c["r_out"] * outside
        - c["a_col"] * c["r_col"] * colliding
    )
    return reward, found_after, outside.sum(axis=1), colliding.sum(axis=1)


def expected_motion(config, before, action):
    """(positions, yaw) after one step by SPEC §2.1, or None where too close to call."""
    p, yaw = as_np(before["positions"]), as_np(before["yaw"])
    new_yaw = yaw + YAW_DELTAS[action.numpy()]
    speed = config.get("speed", 1.0)
    velocity = speed * np.stack((np.cos(new_yaw), np.sin(new_yaw)), axis=-1)
    n = p.shape[1]
    if config["apf"] and n > 1:
        offsets = p[:, :, None, :] - p[:, None, :, :]
        d = np.linalg.norm(offsets, axis=-1)
        off_diagonal = ~np.eye(n, dtype=bool)
        if (d[:, off_diagonal] < 1e-3).any() or (np.abs(d - 3.0) < MARGIN).any():
            return None, None
        active = (d <= 3.0) & off_diagonal
        magnitude = np.where(active, 0.8 * speed / np.maximum(d, 0.5), 0.0)
        unit = offsets / np.where(d > 0, d, 1.0)[..., None]
        velocity = velocity + (magnitude[..., None] * unit).sum(axis=2)
    return p + velocity, new_yaw


# -- properties --------------------------------------------------------------------------
@SETTINGS
@given(scenarios())
def test_reward_matches_the_spec_formula(target_dir, scenario):
    num_envs, config, targets, actions, seed, start = scenario
    env = build(target_dir, num_envs, config, targets, seed)
    checked = 0
    for before, out, after, _ in run(env, actions, start):
        expected = expected_rewards(config, env.n_uavs, before, after)
        if expected is None:
            continue
        reward, found_after, outside, colliding = expected
        assert np.array_equal(after["found"].numpy(), found_after)
        got = as_np(out["agents", "reward"][..., 0])
        scale = 1.0 + max(config[k] for k in WEIGHTS) ** 2
        np.testing.assert_allclose(got, reward, rtol=1e-5, atol=1e-5 * scale)
        # The statistics count the same outcome parts.
        oob = after["out_of_bounds_steps"] - before["out_of_bounds_steps"]
        assert np.array_equal(oob.numpy(), outside)
        col = after["collisions"] - before["collisions"]
        assert np.array_equal(col.numpy(), colliding)
        checked += 1
    assert checked > 0 or len(actions) < 3


@SETTINGS
@given(scenarios())
def test_motion_matches_the_spec_rule(target_dir, scenario):
    num_envs, config, targets, actions, seed, start = scenario
    env = build(target_dir, num_envs, config, targets, seed)
    size = torch.tensor([env.config.width, env.config.height])
    for k, (before, _, after, _) in enumerate(run(env, actions, start)):
        # Targets: static, or a random-walk step of exactly target_speed unless clipped.
        walk = torch.linalg.vector_norm(after["targets"] - before["targets"], dim=-1)
        speed = config["target_speed"]
        assert (walk <= speed + 1e-5).all()
        interior = ((before["targets"] > speed) & (before["targets"] < size - speed)).all(-1)
        torch.testing.assert_close(walk[interior], torch.full_like(walk[interior], speed))
        positions, yaw = expected_motion(config, before, actions[k])
        if positions is None:
            continue
        np.testing.assert_allclose(as_np(after["positions"]), positions, rtol=0, atol=1e-4)
        got = as_np(after["yaw"])
        assert ((got > -math.pi) & (got <= PI32)).all()
        np.testing.assert_allclose(np.cos(got), np.cos(yaw), atol=1e-5)
        np.testing.assert_allclose(np.sin(got), np.sin(yaw), atol=1e-5)


@SETTINGS
@given(scenarios())
def test_found_flags_are_monotone_within_an_episode(target_dir, scenario):
    num_envs, config, targets, actions, seed, start = scenario
    env = build(target_dir, num_envs, config, targets, seed)
    m = env.n_targets
    for before, out, after, was_reset in run(env, actions, start):
        # A row starting an episode starts with nothing found.
        assert not before["found"][was_reset].any()
        assert (after["found"] | ~before["found"]).all()  # never reverts
        state_found = out["state"][:, 4 * env.n_uavs :].view(num_envs, m, 3)[..., 2]
        assert torch.equal(state_found.bool(), after["found"])
        count = out["stats", "targets_found"][:, 0]
        assert torch.equal(count, after["found"].sum(-1))
        assert (count >= before["found"].sum(-1)).all()
        assert torch.equal(out["terminated"][:, 0], after["found"].all(-1))
        truncated = (after["t"] >= config["t_limit"]) & ~after["found"].all(-1)
        assert torch.equal(out["truncated"][:, 0], truncated)
        assert torch.equal(out["done"][:, 0], truncated | out["terminated"][:, 0])
        assert torch.equal(out["stats", "episode_length"][:, 0], after["t"])
        assert (after["t"] <= config["t_limit"]).all()


@SETTINGS
@given(scenarios())
def test_observation_and_state_stay_within_documented_bounds(target_dir, scenario):
    num_envs, config, targets, actions, seed, start = scenario
    env = build(target_dir, num_envs, config, targets, seed)
    n, m = env.n_uavs, env.n_targets
    for _, out, _, _ in run(env, actions, start):
        obs = out["agents", "observation"]
        assert obs.shape == (num_envs, n, env.obs_dim)
        assert torch.isfinite(obs).all()
        blocks = 1 if config["obs"] == "local" else n
        readings = obs[..., : 5 * blocks].reshape(num_envs, n, blocks, 5)
        cos, sin, share = readings[..., 2], readings[..., 3], readings[..., 4]
        assert ((cos >= -1) & (cos <= 1) & (sin >= -1) & (sin <= 1)).all()
        torch.testing.assert_close(cos**2 + sin**2, torch.ones_like(cos), atol=1e-5, rtol=0)
        assert ((share >= 0) & (share <= 1)).all()
        counts = share * m
        torch.testing.assert_close(counts, counts.round(), atol=1e-5, rtol=0)
        rest = obs[..., 5 * blocks :]
        if config["obs"] == "team":
            flags = rest[..., :m]
            assert ((flags == 0) | (flags == 1)).all()
            rest = rest[..., m:]
        if config["agent_id"]:
            assert torch.equal(rest, torch.eye(n).expand(num_envs, n, n))
        else:
            assert rest.shape[-1] == 0
        state = out["state"]
        assert state.shape == (num_envs, 4 * n + 3 * m)
        assert torch.isfinite(state).all()
        uav = state[:, : 4 * n].view(num_envs, n, 4)
        # Block 0 is the UAV's own reading, then its teammates in index order.
        for i in range(n):
            order = [i, *(j for j in range(n) if j != i)][:blocks]
            assert torch.equal(readings[:, i, :, :4], uav[:, order])
        assert ((uav[..., 2:] >= -1) & (uav[..., 2:] <= 1)).all()
        target = state[:, 4 * n :].view(num_envs, m, 3)
        assert ((target[..., :2] >= 0) & (target[..., :2] <= 1)).all()  # targets stay on the map
        assert ((target[..., 2] == 0) | (target[..., 2] == 1)).all()


@SETTINGS
@given(scenarios())
def test_team_reward_is_the_sum_of_agent_rewards(target_dir, scenario):
    num_envs, config, targets, actions, seed, start = scenario
    env = build(target_dir, num_envs, config, targets, seed)
    episode = torch.zeros(num_envs, dtype=torch.float64)
    for _, out, _, was_reset in run(env, actions, start):
        team = out["reward"][:, 0].double()
        torch.testing.assert_close(
            team, out["agents", "reward"][..., 0].double().sum(-1), rtol=1e-5, atol=1e-3
        )
        episode = torch.where(was_reset, team, episode + team)
        torch.testing.assert_close(
            out["stats", "episode_reward"][:, 0].double(), episode, rtol=1e-4, atol=1e-2
        )


@st.composite
def arbitrary_worlds(draw):
    """Any start (coincident, far outside), any yaw, any actions, any spawn mode."""
    num_envs, config, targets, actions, seed, _ = draw(scenarios(max_steps=30))
    return num_envs, config, targets, actions, seed, draw(starts(config["n_uavs"]))


@SETTINGS
@given(arbitrary_worlds())
def test_no_nan_or_inf_from_any_start_and_actions(target_dir, world):
    num_envs, config, targets, actions, seed, (positions, yaw) = world
    env = build(target_dir, num_envs, config, targets, seed)
    td = env.set_world(positions=torch.tensor(positions), yaw=torch.tensor(yaw))
    for action in actions:
        td["agents", "action"] = action
        full, td = env.step_and_maybe_reset(td)
        for key in full["next"].keys(include_nested=True, leaves_only=True):
            value = full["next", key]
            if value.is_floating_point():
                assert torch.isfinite(value).all(), key
        for key, value in env.world.items():
            if value.is_floating_point():
                assert torch.isfinite(value).all(), key
        got = env.world["yaw"].double()
        assert ((got > -math.pi) & (got <= PI32)).all()
