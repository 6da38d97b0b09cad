"""Spec conformance of `UAVSearchEnv` (SPEC §2.5, §2.6).

`check_env_specs` over the full grid of batch size, team size, observation preset,
spawn mode and agent_id; the observation width of every preset and the exact layout of
the per-UAV observation and of the global state.
"""

from __future__ import annotations

import itertools
import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from envs import UAVSearchEnv
from envs.config import OBS_PRESETS, SPAWN_MODES

N_UAVS = (1, 3, 5, 20)
NUM_ENVS = (1, 4)


GRID = list(itertools.product(NUM_ENVS, N_UAVS, OBS_PRESETS, SPAWN_MODES, (False, True)))


def _write_targets(path, rows):
    lines = ["id,determinate,x,y", *(f"{i + 1},{d},{x},{y}" for i, (d, x, y) in enumerate(rows))]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


@pytest.mark.parametrize(("num_envs", "n_uavs", "obs", "spawn", "agent_id"), GRID)
def test_check_env_specs(num_envs, n_uavs, obs, spawn, agent_id):
    env = UAVSearchEnv(
        num_envs=num_envs, n_uavs=n_uavs, obs=obs, spawn=spawn, agent_id=agent_id, seed=3
    )
    check_env_specs(env, seed=0)
    m = env.n_targets
    expected = {"paper": 5 * n_uavs, "local": 5, "team": 5 * n_uavs + m}[obs]
    expected += n_uavs if agent_id else 0
    assert env.obs_dim == expected
    td = env.rollout(3, break_when_any_done=False)
    assert td["next", "agents", "observation"].shape == (num_envs, 3, n_uavs, expected)
    assert td["next", "state"].shape == (num_envs, 3, 4 * n_uavs + 3 * m)
    assert td["next", "agents", "reward"].shape == (num_envs, 3, n_uavs, 1)
    assert td["next", "reward"].shape == (num_envs, 3, 1)
    assert td["agents", "action"].shape == (num_envs, 3, n_uavs)


@pytest.mark.parametrize("m", [1, 3])
@pytest.mark.parametrize("obs", OBS_PRESETS)
def test_check_env_specs_custom_target_count(tmp_path, m, obs):
    rows = [("true", 10.0 + 5 * k, 40.0) for k in range(m)]
    path = _write_targets(tmp_path / "t.csv", rows)
    env = UAVSearchEnv(num_envs=2, n_uavs=2, obs=obs, targets_file=path, agent_id=True, seed=0)
    check_env_specs(env, seed=0)
    assert env.n_targets == m
    expected = {"paper": 10, "local": 5, "team": 10 + m}[obs] + 2
    assert env.obs_dim == expected
    assert env.observation_spec["agents", "observation"].shape == (2, 2, expected)
    assert env.observation_spec["state"].shape == (2, 4 * 2 + 3 * m)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize(
    ("num_envs", "n_uavs", "obs", "spawn"), [(1, 1, "local", "corner"), (4, 5, "team", "random")]
)
def test_check_env_specs_cuda(num_envs, n_uavs, obs, spawn):
    env = UAVSearchEnv(num_envs=num_envs, n_uavs=n_uavs, obs=obs, spawn=spawn, device="cuda")
    check_env_specs(env, seed=0)
    td = env.rollout(5)
    assert td.device.type == "cuda"
    assert td["next", "agents", "observation"].device.type == "cuda"
    assert env.world["positions"].device.type == "cuda"


def test_default_obs_dims():
    # The paper's 15 targets; n = 3.
    assert UAVSearchEnv(n_uavs=3).obs_dim == 15
    assert UAVSearchEnv(n_uavs=3, obs="local").obs_dim == 5
    assert UAVSearchEnv(n_uavs=3, obs="team").obs_dim == 30
    assert UAVSearchEnv(n_uavs=3, obs="team", agent_id=True).obs_dim == 33
    assert UAVSearchEnv(n_uavs=4, obs="local", agent_id=True).obs_dim == 9
    env = UAVSearchEnv(n_uavs=5)
    assert env.n_targets == 15
    assert env.observation_spec["state"].shape == (1, 4 * 5 + 3 * 15)


def _scenario(tmp_path, **kwargs):
    """n = 3 UAVs and m = 2 targets in a hand-made world (UAV 2 sits outside the map)."""
    path = _write_targets(tmp_path / "t.csv", [("true", 40.0, 40.0), ("true", 5.0, 35.0)])
    env = UAVSearchEnv(n_uavs=3, targets_file=path, width=50.0, height=40.0, **kwargs)
    td = env.set_world(
        positions=torch.tensor([[[10.0, 20.0], [35.0, 34.0], [-5.0, 8.0]]]),
        yaw=torch.tensor([[0.0, math.pi / 2, -math.pi / 3]]),
        targets=torch.tensor([[[40.0, 38.0], [5.0, 30.0]]]),
        found=torch.tensor([[True, False]]),
    )
    return env, td


# Hand-computed readings [x/w, y/h, cos, sin, c/m] for the scenario above (w=50, h=40).
# UAV 0 at (10, 20): target 1 at (5, 30) is sqrt(125) ~ 11.2 away -> c = 0.
# UAV 1 at (35, 34): target 0 at (40, 38) is sqrt(41) ~ 6.4 away -> c = 1.
# UAV 2 at (-5, 8): both targets far -> c = 0.
R0 = [0.2, 0.5, 1.0, 0.0, 0.0]
R1 = [0.7, 0.85, 0.0, 1.0, 0.5]
R2 = [-0.1, 0.2, 0.5, -math.sqrt(3) / 2, 0.0]


def _close(actual, expected):
    torch.testing.assert_close(
        actual, torch.tensor(expected, dtype=torch.float32), atol=1e-6, rtol=0
    )


def test_state_layout_exact(tmp_path):
    _, td = _scenario(tmp_path)
    expected = [
        *R0[:4],
        *R1[:4],
        *R2[:4],
        0.8,
        0.95,
        1.0,  # target 0: (40, 38) / (50, 40), found
        0.1,
        0.75,
        0.0,  # target 1: (5, 30) / (50, 40), not found
    ]
    assert td["state"].shape == (1, 4 * 3 + 3 * 2)
    _close(td["state"][0], expected)


def test_paper_observation_layout_exact(tmp_path):
    _, td = _scenario(tmp_path)
    obs = td["agents", "observation"][0]
    _close(obs[0], R0 + R1 + R2)
    _close(obs[1], R1 + R0 + R2)
    _close(obs[2], R2 + R0 + R1)


def test_local_observation_layout_exact(tmp_path):
    _, td = _scenario(tmp_path, obs="local")
    _close(td["agents", "observation"][0], [R0, R1, R2])


def test_team_observation_layout_with_agent_id_exact(tmp_path):
    _, td = _scenario(tmp_path, obs="team", agent_id=True)
    obs = td["agents", "observation"][0]
    flags = [1.0, 0.0]
    _close(obs[0], R0 + R1 + R2 + flags + [1.0, 0.0, 0.0])
    _close(obs[1], R1 + R0 + R2 + flags + [0.0, 1.0, 0.0])
    _close(obs[2], R2 + R0 + R1 + flags + [0.0, 0.0, 1.0])


def test_observation_after_step_matches_state(tmp_path):
    env, td = _scenario(tmp_path, obs="team")
    td["agents", "action"] = torch.tensor([[0, 0, 0]])
    out = env.step(td)["next"]
    state = out["state"][0]
    obs = out["agents", "observation"][0]
    # UAV 1 flew up by 1 to (35, 35); the state's UAV block is the obs's first 4 of each reading.
    _close(state[4:8], [0.7, 0.875, 0.0, 1.0])
    for i in range(3):
        torch.testing.assert_close(obs[i, :4], state[4 * i : 4 * i + 4])
    # Team flags follow the state's found column.
    torch.testing.assert_close(obs[:, 15:], state[12:].view(2, 3)[:, 2].expand(3, 2))
