"""Target layouts (SPEC §2.2, v2).

Expected target positions are recomputed here from the documented draw order of
`dynamics.place_targets` on a copy of the generator: shifted draws the per-episode
offsets `[B, 1, 2]`, then the jitter `[B, m, 2]`; uniform draws `[B, m, 2]` only.
"""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from envs import ConfigError, EnvConfig, UAVSearchEnv, dynamics
from envs.config import LAYOUTS


def write_targets(path, rows):
    lines = ["id,determinate,x,y"]
    lines += [f"{i + 1},{str(d).lower()},{x!r},{y!r}" for i, (d, x, y) in enumerate(rows)]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def make_env(tmp_path, targets, **kwargs):
    kwargs.setdefault("seed", 0)
    return UAVSearchEnv(targets_file=write_targets(tmp_path / "targets.csv", targets), **kwargs)


def step(env, actions):
    batch, n = env.batch_size[0], env.n_uavs
    action = torch.as_tensor(actions, dtype=torch.int64).expand(batch, n)
    td = TensorDict({"agents": TensorDict({"action": action}, batch_size=(batch, n))}, (batch,))
    return env.step(td)["next"]


# -- shifted: hand-computed offsets ------------------------------------------------------
def test_shifted_offsets_and_jitter_follow_the_documented_draws():
    # Two determinate targets and one indeterminate, 50 x 50 map, shift window [1, 49]^2.
    listed = torch.tensor([[10.0, 20.0], [30.0, 25.0], [20.0, 40.0]])
    determinate = torch.tensor([True, True, False])
    config = EnvConfig(layout="shifted", target_jitter=2.0)
    B = 6
    generator = torch.Generator().manual_seed(17)
    replay = torch.Generator().manual_seed(17)
    got = dynamics.place_targets(listed, determinate, config, B, generator)
    u = torch.rand((B, 1, 2), generator=replay)
    # Offsets keep min x = 10 >= 1, max x = 30 <= 49, min y = 20 >= 1, max y = 40 <= 49:
    # dx in [1 - 10, 49 - 30] = [-9, 19] and dy in [1 - 20, 49 - 40] = [-19, 9].
    dx = -9.0 + 28.0 * u[:, 0, 0]
    dy = -19.0 + 28.0 * u[:, 0, 1]
    v = torch.rand((B, 3, 2), generator=replay) * 2 - 1  # then the jitter, [-1, 1) * 2
    for b in range(B):
        for i in range(3):
            x = listed[i, 0] + dx[b] + (0.0 if determinate[i] else 2.0 * v[b, i, 0])
            y = listed[i, 1] + dy[b] + (0.0 if determinate[i] else 2.0 * v[b, i, 1])
            expected = [min(max(float(x), 0.0), 50.0), min(max(float(y), 0.0), 50.0)]
            torch.testing.assert_close(got[b, i], torch.tensor(expected), atol=1e-5, rtol=0)
    # One offset per episode: both determinate targets moved by the same vector.
    torch.testing.assert_close(got[:, 0] - listed[0], got[:, 1] - listed[1], atol=1e-5, rtol=0)
    assert not torch.allclose(got[0, 0], got[1, 0])  # and it differs between episodes


def test_shifted_layout_that_just_fits_cannot_move():
    # The bounding box is the whole window on x and 10 of 48 on y: dx = 0, dy in [-9, 29].
    listed = torch.tensor([[1.0, 10.0], [49.0, 20.0]])
    determinate = torch.tensor([True, True])
    config = EnvConfig(layout="shifted")
    got = dynamics.place_targets(listed, determinate, config, 500, torch.Generator())
    assert (got[..., 0] == listed[:, 0]).all()
    dy = got[:, 0, 1] - 10.0
    assert (dy >= -9.0 - 1e-5).all() and (dy <= 29.0 + 1e-5).all()
    assert dy.min() < -8.0 and dy.max() > 28.0  # spread over the whole range
    torch.testing.assert_close(got[:, 1, 1] - 20.0, dy, atol=1e-5, rtol=0)


def test_shift_bounds():
    listed = torch.tensor([[10.0, 20.0], [30.0, 25.0], [20.0, 40.0]])
    low, high = dynamics.shift_bounds(listed, EnvConfig(width=40.0, height=60.0))
    assert low.tolist() == [-9.0, -19.0]
    assert high.tolist() == [39.0 - 30.0, 59.0 - 40.0]


def test_shifted_episodes_of_table_3():
    env = UAVSearchEnv(num_envs=256, layout="shifted", seed=4)
    listed, det = env.listed_targets, env.determinate
    low, high = dynamics.shift_bounds(listed, env.config)
    offsets = []
    for _ in range(2):
        env.reset()
        targets = env.world["targets"]
        offset = targets[:, det] - listed[det]  # [B, k, 2]
        torch.testing.assert_close(offset, offset[:, :1].expand_as(offset), atol=1e-5, rtol=0)
        offset = offset[:, 0]
        assert (offset >= low - 1e-5).all() and (offset <= high + 1e-5).all()
        moved = listed + offset.unsqueeze(1)  # the whole listed layout, translated
        assert (moved >= 1.0 - 1e-5).all() and (moved <= 49.0 + 1e-5).all()
        jitter = (targets[:, ~det] - moved[:, ~det]).abs()
        assert (jitter <= env.config.target_jitter + 1e-5).all()
        assert ((targets >= 0.0) & (targets <= 50.0)).all()
        offsets.append(offset)
    offsets = torch.cat(offsets)
    # Table 3 spans x in [30, 45] and y in [30, 45]: offsets fill [-29, 4] on both axes.
    assert (offsets.min(0).values < low + 1.0).all() and (offsets.max(0).values > high - 1.0).all()


def test_shifted_with_zero_jitter_is_an_exact_translation():
    env = UAVSearchEnv(num_envs=32, layout="shifted", target_jitter=0.0, seed=1)
    env.reset()
    targets, listed = env.world["targets"], env.listed_targets
    offset = targets - listed
    torch.testing.assert_close(offset, offset[:, :1].expand_as(offset), atol=1e-5, rtol=0)


# -- uniform ----------------------------------------------------------------------------
def test_uniform_layout_draws_every_target_on_the_map():
    listed = torch.tensor([[10.0, 20.0], [30.0, 25.0]])
    config = EnvConfig(layout="uniform", width=40.0, height=20.0)
    generator = torch.Generator().manual_seed(3)
    got = dynamics.place_targets(listed, torch.tensor([True, False]), config, 2000, generator)
    expected = torch.rand((2000, 2, 2), generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(got, expected * torch.tensor([40.0, 20.0]), atol=0, rtol=0)
    assert ((got >= 0) & (got <= torch.tensor([40.0, 20.0]))).all()
    assert got[..., 0].max() > 39.0 and got[..., 1].max() > 19.0 and got.min() < 0.1


def test_fixed_layout_draws_exactly_what_it_did_before_layouts():
    listed, determinate = EnvConfig().load_targets()
    got = dynamics.place_targets(
        listed, determinate, EnvConfig(), 8, torch.Generator().manual_seed(5)
    )
    noise = torch.rand((8, 15, 2), generator=torch.Generator().manual_seed(5)) * 2 - 1
    expected = (listed + 2.0 * noise * (~determinate).unsqueeze(-1)).clamp(0.0, 50.0)
    torch.testing.assert_close(got, expected, atol=0, rtol=0)


# -- batch independence and partial resets -----------------------------------------------
@pytest.mark.parametrize("layout", LAYOUTS)
def test_batch_rows_are_independent_episodes(layout):
    B, n, config = 4, 3, {"n_uavs": 3, "spawn": "random", "layout": layout, "t_limit": 100}
    batched = UAVSearchEnv(num_envs=B, seed=8, **config)
    batched.reset()
    start = {key: value.clone() for key, value in batched.world.items()}
    singles = []
    for b in range(B):
        single = UAVSearchEnv(num_envs=1, seed=100 + b, **config)
        single.set_world(**{key: value[b : b + 1] for key, value in start.items()})
        singles.append(single)
    generator = torch.Generator().manual_seed(0)
    for _ in range(30):
        actions = torch.randint(0, 3, (B, n), generator=generator)
        out = step(batched, actions)
        for b, single in enumerate(singles):
            one = step(single, actions[b : b + 1])
            for key in one.keys(include_nested=True, leaves_only=True):
                assert torch.equal(out[key][b : b + 1], one[key]), (b, key)
    # A partial reset draws a new layout for the reset row only.
    before = batched.world["targets"].clone()
    batched.reset(TensorDict({"_reset": torch.tensor([[False], [True], [False], [False]])}, (B,)))
    after = batched.world["targets"]
    assert torch.equal(after[[0, 2, 3]], before[[0, 2, 3]])
    assert not torch.equal(after[1], before[1])


# -- configuration -----------------------------------------------------------------------
def test_unknown_layout_names_the_field_and_the_choices():
    with pytest.raises(ConfigError, match=r"layout.*fixed.*shifted.*uniform.*'spiral'"):
        UAVSearchEnv(layout="spiral")


def test_shifted_layout_that_cannot_fit_fails_at_construction(tmp_path):
    targets = ((True, 0.5, 10.0), (False, 49.6, 30.0))  # spans 49.1 > 48 on x
    with pytest.raises(ConfigError, match=r"layout='shifted'.*49\.1 x 20.*layout='fixed'"):
        make_env(tmp_path, targets, layout="shifted")
    for layout in ("fixed", "uniform"):  # any layout that does not shift is fine
        make_env(tmp_path, targets, layout=layout)
    with pytest.raises(ConfigError, match=r"layout='shifted'"):
        # A map at most 2 wide has no shift window at all.
        make_env(tmp_path, ((True, 1.0, 5.0),), layout="shifted", width=1.5, spawn="edge")


@pytest.mark.parametrize("layout", LAYOUTS)
def test_check_env_specs_for_every_layout(layout):
    env = UAVSearchEnv(num_envs=3, n_uavs=2, layout=layout, target_speed=0.4, seed=0)
    check_env_specs(env, seed=0)
    td = env.rollout(60, break_when_any_done=False)  # crosses episode ends (t_limit 50)
    state = td["next", "state"][..., 8:].reshape(3, 60, 15, 3)
    assert ((state[..., :2] >= 0) & (state[..., :2] <= 1)).all()


# -- rendering ---------------------------------------------------------------------------
def test_renderer_draws_the_episode_targets_not_the_listed_ones(monkeypatch):
    import envs.render
    from envs import UAVSearchParallelEnv

    seen = {}

    def capture(**kwargs):
        seen.update(kwargs)
        return None

    monkeypatch.setattr(envs.render, "render_search_map", capture)
    env = UAVSearchParallelEnv(layout="shifted", seed=2, render_mode="rgb_array")
    env.reset()
    env.step(dict.fromkeys(env.agents, 0))
    env.render()
    world = env.batched_env.world["targets"][0].numpy()
    assert (seen["targets"] == world).all()
    assert not (abs(seen["targets"] - env.batched_env.listed_targets.numpy()) < 1e-3).all()


# -- properties --------------------------------------------------------------------------
@st.composite
def layouts(draw):
    layout = draw(st.sampled_from(LAYOUTS))
    width, height = draw(st.sampled_from([(50.0, 50.0), (20.0, 35.0), (3.0, 60.0)]))
    # A shifted layout must fit the shift window; the others may touch the map edges.
    margin = 1.0 if layout == "shifted" else 0.0
    span_x = draw(st.floats(0.0, width - 2 * margin))
    span_y = draw(st.floats(0.0, height - 2 * margin))
    m = draw(st.integers(1, 6))
    corner = (draw(st.floats(0.0, width - span_x)), draw(st.floats(0.0, height - span_y)))
    unit = st.floats(0.0, 1.0)
    rows = [
        (draw(st.booleans()), corner[0] + span_x * draw(unit), corner[1] + span_y * draw(unit))
        for _ in range(m)
    ]
    rows = [(d, min(x, width), min(y, height)) for d, x, y in rows]
    config = {
        "layout": layout,
        "width": width,
        "height": height,
        "target_jitter": draw(st.sampled_from([0.0, 2.0, 7.0])),
        "target_speed": draw(st.sampled_from([0.0, 0.9])),
        "n_uavs": 1,
        "spawn": "edge",
        "t_limit": draw(st.integers(1, 6)),
    }
    return rows, config, draw(st.integers(1, 4)), draw(st.integers(0, 2**31 - 1))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layouts())
def test_every_target_stays_on_the_map(tmp_path_factory, scenario):
    rows, config, num_envs, seed = scenario
    path = tmp_path_factory.mktemp("layout") / "targets.csv"
    env = UAVSearchEnv(
        num_envs=num_envs, seed=seed, targets_file=write_targets(path, rows), **config
    )
    size = torch.tensor([config["width"], config["height"]])
    td = env.rollout(12, break_when_any_done=False)  # several resets when t_limit is short
    targets = td["next", "state"][..., 4:].reshape(num_envs, 12, len(rows), 3)[..., :2] * size
    assert ((targets >= 0) & (targets <= size * (1 + 1e-6))).all()
    env.reset()
    placed = env.world["targets"]
    assert ((placed >= 0) & (placed <= size)).all()
    if config["layout"] == "shifted" and config["target_jitter"] == 0.0:
        # One translation of the whole listed layout, into the shift window.
        offset = placed - env.listed_targets
        torch.testing.assert_close(offset, offset[:, :1].expand_as(offset), atol=1e-4, rtol=0)
        assert (placed >= 1.0 - 1e-4).all() and (placed <= size - 1.0 + 1e-4).all()
    if config["layout"] == "fixed":
        det = env.determinate
        assert torch.equal(placed[:, det], env.listed_targets[det].expand_as(placed[:, det]))
    assert math.isfinite(float(placed.sum()))
