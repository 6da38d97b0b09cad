"""Write tests/data/v2_trajectories.pt: the v2 env's trajectories, for the defaults-unchanged test.

Made once at commit 47726c8 (before any realism field existed) with
`.venv/bin/python -m tests.data.make_v2_trajectories`. For each preset (paper, search,
unknown, dynamic) it runs `UAVSearchEnv(num_envs=3, seed=7)` for 60 steps (past
t_limit, so partial resets happen) with actions drawn from a separate generator, and
stores the observations, state, rewards, done flags and statistics of every step, plus
the generator's state after the run (what the env drew). Rerunning it with every new
field at its default must give the same file; the test compares, it never regenerates.
"""

from __future__ import annotations

from pathlib import Path

import torch

from benchmarl_task.scenarios import env_config
from envs import UAVSearchEnv

PRESETS = ("paper", "search", "unknown", "dynamic")
NUM_ENVS, SEED, STEPS = 3, 7, 60
# The v2 statistics, in the order v2 wrote them (later versions add keys, compared apart).
V2_STATS = (
    "targets_found",
    "out_of_bounds_steps",
    "collisions",
    "episode_length",
    "episode_reward",
    "success_rate",
)
OUT = Path(__file__).with_name("v2_trajectories.pt")


def trajectory(preset: str, **overrides) -> dict[str, torch.Tensor]:
    env = UAVSearchEnv(num_envs=NUM_ENVS, seed=SEED, config=env_config(preset, **overrides))
    actions = torch.randint(
        0, 3, (STEPS, NUM_ENVS, env.n_uavs), generator=torch.Generator().manual_seed(SEED)
    )
    td = env.reset()
    frames = {"reset_observation": td["agents", "observation"].clone()}
    steps = []
    for t in range(STEPS):
        td.set(("agents", "action"), actions[t])
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        steps.append(
            {
                "observation": nxt["agents", "observation"],
                "state": nxt["state"],
                "agent_reward": nxt["agents", "reward"],
                "reward": nxt["reward"],
                "done": nxt["done"],
                "stats": torch.cat([nxt["stats", key].double() for key in V2_STATS], dim=-1),
                "next_observation": td["agents", "observation"],
            }
        )
    for key in steps[0]:
        frames[key] = torch.stack([s[key] for s in steps])
    frames["generator_state"] = env._generator.get_state()
    return frames


def main() -> None:
    torch.save({preset: trajectory(preset) for preset in PRESETS}, OUT)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
