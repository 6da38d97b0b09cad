"""The PettingZoo view (SPEC §2.6), its renderer, the demo and the env-throughput benchmark.

- `parallel_api_test` for 1 and 3 UAVs and every observation preset;
- same seed + same actions: the PettingZoo env and `UAVSearchEnv(num_envs=1)` agree
  exactly, step by step, over whole episodes (reseeded and continued), random spawn,
  moving targets, shifted and uniform layouts and early termination included;
- render returns a non-blank HxWx3 uint8 image; demo and `env_throughput --quick` run.
"""

from __future__ import annotations

import csv
import itertools
import math
import warnings

import numpy as np
import pytest
import torch
from matplotlib.image import imread
from pettingzoo.test import parallel_api_test, parallel_seed_test

from benchmarks import demo
from benchmarks.perf import env_throughput
from envs import UAVSearchEnv, UAVSearchParallelEnv
from envs.config import OBS_PRESETS
from envs.pettingzoo_env import EPISODE_STAT_KEYS


@pytest.mark.parametrize(("n_uavs", "obs"), list(itertools.product((1, 3), OBS_PRESETS)))
def test_parallel_api(n_uavs, obs):
    env = UAVSearchParallelEnv(n_uavs=n_uavs, obs=obs, seed=0)
    with warnings.catch_warnings():
        # The API test only *warns* about wrong key sets; make that a failure here.
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=100)
    assert env.agents == []  # the last episode ended, so no agent is live


def test_spaces_and_state():
    env = UAVSearchParallelEnv(n_uavs=4, obs="team", agent_id=True, seed=1)
    obs, infos = env.reset()
    assert env.possible_agents == ["uav_0", "uav_1", "uav_2", "uav_3"]
    for agent in env.possible_agents:
        assert env.observation_space(agent).contains(obs[agent])
        assert env.action_space(agent).n == 3
        assert set(infos[agent]) == set(EPISODE_STAT_KEYS)
    state = env.state()
    assert state.shape == (4 * 4 + 3 * env.n_targets,)
    assert env.state_space.contains(state)


def _trajectories_match(pz, batched, rng, reset_seed=None):
    """Play one episode with identical random actions in both envs, comparing every step."""
    if reset_seed is not None:
        batched.set_seed(reset_seed)
    td = batched.reset()
    obs, infos = pz.reset(seed=reset_seed)
    agents = pz.possible_agents
    np.testing.assert_array_equal(
        np.stack([obs[a] for a in agents]), td["agents", "observation"][0].numpy()
    )
    np.testing.assert_array_equal(pz.state(), td["state"][0].numpy())
    steps = 0
    while pz.agents:
        actions = rng.integers(0, 3, len(agents))
        td.set(("agents", "action"), torch.as_tensor(actions).unsqueeze(0))
        nxt = batched.step(td)["next"]
        obs, rewards, terms, truncs, infos = pz.step(dict(zip(agents, actions, strict=True)))
        steps += 1
        np.testing.assert_array_equal(
            np.stack([obs[a] for a in agents]), nxt["agents", "observation"][0].numpy()
        )
        assert [rewards[a] for a in agents] == nxt["agents", "reward"][0, :, 0].tolist()
        assert {terms[a] for a in agents} == {bool(nxt["terminated"])}
        assert {truncs[a] for a in agents} == {bool(nxt["truncated"])}
        np.testing.assert_array_equal(pz.state(), nxt["state"][0].numpy())
        for key in EPISODE_STAT_KEYS:
            assert infos[agents[0]][key] == nxt["stats", key].item()
        td = nxt
    assert bool(td["done"])
    return steps, bool(td["terminated"])


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"n_uavs": 5, "spawn": "random"},
        {"n_uavs": 4, "spawn": "random", "target_speed": 0.5, "obs": "team", "agent_id": True},
        {"n_uavs": 2, "spawn": "edge", "obs": "local"},
        {"n_uavs": 3, "sensor_range": 30.0},  # finds everything early: termination path
        {"n_uavs": 3, "spawn": "random", "layout": "shifted"},
        {"n_uavs": 2, "layout": "uniform", "target_speed": 0.3},
        # SPEC §8: every realism axis on at once (draws from the same generator).
        {
            "n_uavs": 3,
            "spawn": "random",
            "detect_prob": 0.7,
            "detect_falloff": 0.5,
            "false_alarm_prob": 0.2,
            "comm_range": 15.0,
            "comm_delay": 2,
            "wind_speed": 0.3,
            "wind_gust": 0.1,
            "obstacles_file": "obstacles_search.csv",
        },
    ],
    ids=[
        "default",
        "random-spawn",
        "moving-targets",
        "edge-local",
        "terminates",
        "shifted",
        "uniform",
        "realism",
    ],
)
def test_same_trajectory_as_batched_env(kwargs):
    seed = 11
    pz = UAVSearchParallelEnv(seed=seed, **kwargs)
    batched = UAVSearchEnv(num_envs=1, seed=seed, **kwargs)
    rng = np.random.default_rng(0)
    ended_by_termination = []
    # Constructor seed, continued generator, then an explicit reseed via reset(seed=...).
    for reset_seed in (None, None, 5):
        steps, terminated = _trajectories_match(pz, batched, rng, reset_seed)
        assert 1 <= steps <= pz.config.t_limit
        ended_by_termination.append(terminated)
    if "sensor_range" in kwargs:
        assert all(ended_by_termination)


@pytest.mark.parametrize("scenario", ["noisy", "comms", "windy", "obstacles"])
def test_parallel_api_on_the_realism_scenarios(scenario):
    from benchmarl_task.scenarios import env_config

    env = UAVSearchParallelEnv(config=env_config(scenario), seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=100)


def test_reset_seed_reproduces_episode():
    env = UAVSearchParallelEnv(n_uavs=3, spawn="random", seed=0)
    first, _ = env.reset(seed=42)
    env.reset(seed=7)
    again, _ = env.reset(seed=42)
    other, _ = env.reset(seed=43)
    assert all(np.array_equal(first[a], again[a]) for a in env.possible_agents)
    assert not all(np.array_equal(first[a], other[a]) for a in env.possible_agents)


def test_pettingzoo_seed_test():
    parallel_seed_test(lambda: UAVSearchParallelEnv(n_uavs=3, spawn="random", target_speed=0.3))


def test_step_errors():
    env = UAVSearchParallelEnv(n_uavs=2, sensor_range=100.0, seed=0)
    env.reset()
    with pytest.raises(KeyError, match="uav_1"):
        env.step({"uav_0": 0})
    with pytest.raises(ValueError, match="actions must be"):
        env.step({"uav_0": 0, "uav_1": 3})
    env.step({"uav_0": 0, "uav_1": 0})  # everything is in range: terminates at once
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"uav_0": 0, "uav_1": 0})
    with pytest.raises(ValueError, match="render_mode"):
        UAVSearchParallelEnv(render_mode="human")


def test_render_rgb_array(tmp_path):
    env = UAVSearchParallelEnv(n_uavs=3, seed=0, render_mode="rgb_array")
    env.reset()
    for _ in range(10):
        env.step(dict.fromkeys(env.agents, 1))
    image = env.render()
    assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8
    assert image.shape[0] >= 200 and image.shape[1] >= 200
    # Not blank: plenty of non-white pixels and many distinct colours.
    assert (image.min(axis=-1) < 200).mean() > 0.01
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20
    path = tmp_path / "frame.png"
    np.testing.assert_array_equal(env.render_frame(path), image)
    assert imread(path).shape[:2] == image.shape[:2]


def test_render_without_mode_returns_none():
    env = UAVSearchParallelEnv(seed=0)
    env.reset()
    assert env.render() is None


def test_demo_writes_png(tmp_path, capsys):
    out = tmp_path / "demo" / "map.png"
    rows = demo.main(["--episodes", "1", "--n-uavs", "2", "--seed", "3", "--out", str(out)])
    assert out.is_file() and imread(out).ndim == 3
    assert len(rows) == 1 and 0 <= rows[0]["targets_found"] <= 15
    assert "mean" in capsys.readouterr().out


def test_env_throughput_quick_csv(tmp_path):
    """One small cell, eager and compiled side by side (one compile: a few seconds)."""
    out = tmp_path / "bench.csv"
    env_throughput.main(["--quick", "--num-envs", "8", "--min-time", "0.01", "--out", str(out)])
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == env_throughput.CSV_COLUMNS
    assert len(rows) == len(env_throughput.QUICK_N_UAVS)
    for key in (
        "eager_env_steps_per_s",
        "compiled_env_steps_per_s",
        "compiled_over_eager",
        "raw_env_steps_per_s",
        "eager_over_raw",
        "compiled_vs_pettingzoo",
    ):
        assert all(float(row[key]) > 0 for row in rows), key
    assert all(math.isfinite(float(row["compile_s"])) for row in rows)
    realism = list(csv.DictReader(out.with_name("bench_realism.csv").open()))
    assert [row["axis"] for row in realism] == list(env_throughput.REALISM_AXES)
    assert float(realism[0]["relative_to_plain"]) == 1.0
    assert all(float(row["env_steps_per_s"]) > 0 for row in realism)


def test_env_throughput_refuses_vectorised_without_compile(capsys):
    """`--vectorised` is a second compiled env: with `--no-compile` it is an argument
    error that names both flags, before anything is measured."""
    with pytest.raises(SystemExit) as error:
        env_throughput.main(["--quick", "--no-compile", "--vectorised"])
    assert error.value.code == 2
    message = capsys.readouterr().err
    assert "--vectorised" in message and "--no-compile" in message
