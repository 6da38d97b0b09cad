"""Constructor options of `UAVSearchEnv` and the package surface (SPEC §2.6, v2).

- seeding: construction draws nothing from the episode stream;
- `.to(device)`: everything moves, the generator is reseeded with the env's last seed;
  `meta` is refused (it has no generator); a CUDA round trip when CUDA is present;
- `rewards=`: "both" | "agents" | "team", each passing `check_env_specs`;
- `import envs` leaves PettingZoo and gymnasium unimported.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from envs import ConfigError, UAVSearchEnv
from envs.uav_search import REWARD_MODES

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {
    "corner": {},
    "random": {"spawn": "random", "n_uavs": 5},
    "shifted-walk": {"spawn": "random", "layout": "shifted", "target_speed": 0.5},
    "uniform": {"layout": "uniform", "spawn": "edge", "n_uavs": 2},
}


def trajectory(env, steps=40, action_seed=9):
    """Reset, then `steps` random joint actions with auto-resets; the outputs, in order."""
    generator = torch.Generator().manual_seed(action_seed)
    td = env.reset()
    frames = [td.clone()]
    for _ in range(steps):
        action = torch.randint(0, 3, (env.batch_size[0], env.n_uavs), generator=generator)
        td["agents", "action"] = action.to(env.device)
        out, td = env.step_and_maybe_reset(td)
        frames.append(out.clone())
    return frames


def assert_same(frames_a, frames_b):
    assert len(frames_a) == len(frames_b)
    for a, b in zip(frames_a, frames_b, strict=True):
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        for key in a.keys(include_nested=True, leaves_only=True):
            assert torch.equal(a[key].cpu(), b[key].cpu()), key


# -- seeding -----------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(CONFIGS))
def test_constructor_seed_equals_set_seed_then_reset(name):
    config = {"num_envs": 3, "t_limit": 15, **CONFIGS[name]}
    constructed = UAVSearchEnv(seed=5, **config)
    preview = {key: value.clone() for key, value in constructed.world.items()}
    first = trajectory(constructed)
    reseeded = UAVSearchEnv(seed=5, **config)
    reseeded.set_seed(5)
    other = UAVSearchEnv(seed=77, **config)
    trajectory(other, steps=7)  # any history
    other.set_seed(5)
    assert_same(first, trajectory(reseeded))
    assert_same(first, trajectory(other))
    # The world that exists before the first reset is the one that reset draws.
    fresh = UAVSearchEnv(seed=5, **config)
    fresh.reset()
    for key, value in preview.items():
        assert torch.equal(fresh.world[key], value), key


@pytest.mark.parametrize("name", list(CONFIGS))
def test_a_saved_rng_state_replays_the_draws_that_followed_it(name):
    """get_rng_state / set_rng_state: what a checkpoint saves and a resume restores."""
    env = UAVSearchEnv(seed=9, num_envs=3, t_limit=15, **CONFIGS[name])
    trajectory(env, steps=4)  # any history
    saved = env.get_rng_state()
    after = trajectory(env)
    trajectory(env, steps=6)  # draws on past it
    env.set_rng_state(saved)
    assert_same(after, trajectory(env))


def test_construction_still_fails_when_the_spawn_cannot_fit(tmp_path):
    # 9 UAVs more than rho0 apart do not fit on 6 x 6: only rejection sampling can tell, and
    # it now runs on the throwaway generator, still at construction.
    targets = tmp_path / "one.csv"
    targets.write_text("id,determinate,x,y\n1,true,3,3\n")
    with pytest.raises(ConfigError, match=r"spawn='random'.*n_uavs=9"):
        UAVSearchEnv(n_uavs=9, spawn="random", width=6.0, height=6.0, targets_file=str(targets))


def test_pettingzoo_constructor_seed_equals_reset_seed():
    from envs import UAVSearchParallelEnv

    config = {"n_uavs": 3, "spawn": "random", "layout": "shifted"}
    first, _ = UAVSearchParallelEnv(seed=12, **config).reset()
    again, _ = UAVSearchParallelEnv(seed=0, **config).reset(seed=12)
    batched = UAVSearchEnv(num_envs=1, seed=0, **config)
    batched.set_seed(12)
    obs = batched.reset()["agents", "observation"][0].numpy()
    for index, agent in enumerate(sorted(first)):
        np.testing.assert_array_equal(first[agent], again[agent])
        np.testing.assert_array_equal(first[agent], obs[index])


# -- devices -----------------------------------------------------------------------------
def test_to_the_same_device_is_a_no_op_that_keeps_the_stream():
    a, b = UAVSearchEnv(seed=3, spawn="random"), UAVSearchEnv(seed=3, spawn="random")
    a.reset()
    b.reset()
    assert a.to("cpu") is a and a.cpu() is a
    assert_same([a.reset()], [b.reset()])  # the second episode of both: not reseeded


def test_meta_device_is_refused_and_the_env_is_left_as_it_was():
    env = UAVSearchEnv(num_envs=2, seed=0)
    env.reset()
    before = {key: value.clone() for key, value in env.world.items()}
    with pytest.raises(ValueError, match=r"'meta'.*torch.Generator.*cpu or cuda"):
        env.to("meta")
    assert env.device == torch.device("cpu")
    assert env.observation_spec.device == torch.device("cpu")
    for key, value in env.world.items():
        assert value.device.type == "cpu" and torch.equal(value, before[key])
    check_env_specs(env, seed=0)
    with pytest.raises(ValueError, match=r"'meta'"):
        UAVSearchEnv(device="meta")


CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")


@CUDA
@pytest.mark.parametrize("name", list(CONFIGS))
def test_to_cuda_moves_everything_and_matches_an_env_built_there(name):
    config = {"num_envs": 4, "t_limit": 15, "obs": "team", **CONFIGS[name]}
    env = UAVSearchEnv(seed=21, **config).to("cuda")
    assert env.device.type == "cuda"
    tensors = [*env.world.values(), env.listed_targets, env.determinate, env._order]
    assert all(tensor.device.type == "cuda" for tensor in tensors)
    assert env._generator.device.type == "cuda"
    assert all(spec.device.type == "cuda" for spec in (env.observation_spec, env.action_spec))
    built = UAVSearchEnv(seed=21, device="cuda", **config)
    assert_same(trajectory(env), trajectory(built))
    check_env_specs(env, seed=0)
    td = env.rollout(20, break_when_any_done=False)
    assert td.device.type == "cuda" and td["next", "agents", "reward"].device.type == "cuda"
    back = env.cpu()
    assert back.world["positions"].device.type == "cpu" and back._generator.device.type == "cpu"
    check_env_specs(back, seed=0)


# -- reward keys -------------------------------------------------------------------------
@pytest.mark.parametrize("rewards", REWARD_MODES)
def test_reward_modes(rewards):
    env = UAVSearchEnv(num_envs=3, n_uavs=4, spawn="random", seed=2, rewards=rewards)
    check_env_specs(env, seed=0)
    expected = {
        "both": {"reward", ("agents", "reward")},
        "agents": {("agents", "reward")},
        "team": {"reward"},
    }[rewards]
    assert set(env.reward_keys) == expected
    assert env.done_keys == ["done", "terminated", "truncated"]
    assert env.reset_keys == ["_reset"]
    env.set_seed(2)  # check_env_specs reseeded it
    frames = trajectory(env, steps=60)
    reference = trajectory(UAVSearchEnv(num_envs=3, n_uavs=4, spawn="random", seed=2), steps=60)
    for got, want in zip(frames[1:], reference[1:], strict=True):
        nxt = got["next"]
        assert set(nxt.keys(True, True)) & {"reward", ("agents", "reward")} == expected
        for key in expected:  # the same numbers as the default mode
            assert torch.equal(nxt[key], want["next", key])
        assert torch.equal(nxt["done"], want["next", "done"])


def test_bad_rewards_mode_names_the_option():
    with pytest.raises(ConfigError, match=r"rewards must be one of.*both.*agents.*team.*'per'"):
        UAVSearchEnv(rewards="per")


def test_pettingzoo_view_always_uses_both_rewards():
    from envs import UAVSearchParallelEnv

    env = UAVSearchParallelEnv(n_uavs=2, seed=0)
    assert env.batched_env.rewards == "both"
    with pytest.raises(TypeError, match="rewards"):
        UAVSearchParallelEnv(rewards="team")


def test_partial_reset_with_team_rewards_only():
    env = UAVSearchEnv(num_envs=2, seed=0, rewards="team")
    env.reset()
    env.reset(TensorDict({"_reset": torch.tensor([[True], [False]])}, batch_size=(2,)))
    assert env.world["t"].tolist() == [0, 0]


# -- package surface ---------------------------------------------------------------------
LAZY_IMPORT = """
import sys
import envs
env = envs.UAVSearchEnv(num_envs=2, seed=0)
env.rollout(3)
assert "pettingzoo" not in sys.modules, "pettingzoo imported"
assert "gymnasium" not in sys.modules, "gymnasium imported"
assert "UAVSearchParallelEnv" in dir(envs)
view = envs.UAVSearchParallelEnv(n_uavs=2, seed=0)
view.reset()
assert "pettingzoo" in sys.modules
from envs import UAVSearchParallelEnv, dynamics
assert UAVSearchParallelEnv is envs.pettingzoo_env.UAVSearchParallelEnv
try:
    envs.NoSuchThing
except AttributeError as error:
    assert "NoSuchThing" in str(error)
else:
    raise AssertionError("no AttributeError")
print("ok")
"""


def test_import_envs_does_not_import_pettingzoo_or_gymnasium():
    result = subprocess.run(
        [sys.executable, "-c", LAZY_IMPORT],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip().endswith("ok")
