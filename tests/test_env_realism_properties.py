"""Properties of the realism axes (SPEC §8) under hypothesis, reproducibility and specs.

For any mix of the §8 fields: positions stay finite, every reading's count c lies in
[0, m + 1], every received flag is 0 or 1 and a missing block is six zeros; two envs
with the same seed are bit-identical; check_env_specs passes on cpu (and cuda).
"""

from __future__ import annotations

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from torchrl.envs.utils import check_env_specs

from benchmarl_task.scenarios import env_config
from envs import UAVSearchEnv

SETTINGS = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
REALISM_SCENARIOS = ("noisy", "comms", "windy", "obstacles")


@st.composite
def realism_configs(draw):
    return {
        "n_uavs": draw(st.integers(1, 5)),
        "spawn": "random",
        "detect_prob": draw(st.floats(0.05, 1.0)),
        "detect_falloff": draw(st.floats(0.0, 1.0)),
        "false_alarm_prob": draw(st.sampled_from([0.0, 0.3, 0.99])),
        "comm_range": draw(st.sampled_from([None, 0.0, 8.0, 100.0])),
        "comm_delay": draw(st.integers(0, 4)),
        "wind_speed": draw(st.sampled_from([0.0, 0.3, 2.0])),
        "wind_direction": draw(st.sampled_from([None, 0.0, 225.0])),
        "wind_gust": draw(st.sampled_from([0.0, 0.1, 1.0])),
        "obstacles_file": draw(st.sampled_from(["", "obstacles_search.csv"])),
        "agent_id": draw(st.booleans()),
    }


def rollout(env: UAVSearchEnv, steps: int, seed: int):
    actions = torch.randint(
        0, 3, (steps, *env.batch_size, env.n_uavs), generator=torch.Generator().manual_seed(seed)
    )
    td = env.reset()
    frames = [td["agents", "observation"].clone()]
    for t in range(steps):
        td.set(("agents", "action"), actions[t])
        out, td = env.step_and_maybe_reset(td)
        frames.append(out["next", "agents", "observation"])
    return torch.stack(frames), out


@given(realism_configs(), st.integers(0, 2**31 - 1))
@SETTINGS
def test_positions_finite_counts_bounded_received_binary(kwargs, seed):
    env = UAVSearchEnv(num_envs=3, seed=seed, **kwargs)
    n, m = env.n_uavs, env.n_targets
    obs, _ = rollout(env, 55, seed)  # past t_limit: partial resets included
    assert torch.isfinite(env.world["positions"]).all()
    assert torch.isfinite(obs).all()
    own_count = obs[..., 4] * m
    assert ((own_count > -1e-4) & (own_count < m + 1 + 1e-4)).all()
    torch.testing.assert_close(own_count, own_count.round())
    if n > 1 and (kwargs["comm_range"] is not None or kwargs["comm_delay"] > 0):
        blocks = obs[..., 5 : 5 + 6 * (n - 1)].unflatten(-1, (n - 1, 6))
        received = blocks[..., 5]
        assert set(received.unique().tolist()) <= {0.0, 1.0}
        missing = blocks[received == 0]
        assert torch.equal(missing, torch.zeros_like(missing))
        counts = blocks[..., 4] * m
        assert ((counts > -1e-4) & (counts < m + 1 + 1e-4)).all()


@pytest.mark.parametrize("scenario", REALISM_SCENARIOS)
def test_seeded_runs_are_bit_reproducible(scenario):
    first, _ = rollout(UAVSearchEnv(num_envs=4, seed=3, config=env_config(scenario)), 60, 1)
    again, _ = rollout(UAVSearchEnv(num_envs=4, seed=3, config=env_config(scenario)), 60, 1)
    other, _ = rollout(UAVSearchEnv(num_envs=4, seed=4, config=env_config(scenario)), 60, 1)
    assert torch.equal(first, again)
    assert not torch.equal(first, other)


DEVICES = ["cpu", *(["cuda"] if torch.cuda.is_available() else [])]


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("scenario", REALISM_SCENARIOS)
def test_check_env_specs_on_the_realism_scenarios(scenario, device):
    env = UAVSearchEnv(num_envs=4, seed=0, device=device, config=env_config(scenario))
    check_env_specs(env)
    obs, out = rollout(env, 55, 0)
    assert obs.device.type == device
    assert out["next", "stats", "obstacle_steps"].dtype == torch.int64


def test_moving_to_another_device_keeps_the_discs():
    env = UAVSearchEnv(num_envs=2, seed=0, config=env_config("obstacles")).to("cpu")
    assert env.discs.device.type == "cpu"
