"""Uniform-random-policy episodes on the PettingZoo env: a stats table and a rendered map.

    python -m benchmarks.demo [--episodes 5] [--n-uavs 3] [--seed 0] [--out demo/search_map.png]

Episode k is reset with seed `seed + k` and the actions come from a numpy generator
seeded with `seed`, so the whole demo is reproducible. The PNG shows the final map of
the first episode (trails, sensor circles, found and unfound targets).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from envs import UAVSearchParallelEnv
from envs.pettingzoo_env import EPISODE_STAT_KEYS

# (stats key, column title, decimals shown per episode)
TABLE_COLUMNS = (
    ("episode", "episode", 0),
    ("targets_found", "targets found", 0),
    ("episode_reward", "team reward", 1),
    ("out_of_bounds_steps", "out-of-bounds steps", 0),
    ("collisions", "collisions", 0),
    ("episode_length", "length", 0),
)


def run_random_episode(
    env: UAVSearchParallelEnv, seed: int, rng: np.random.Generator
) -> dict[str, Any]:
    """Play one episode with uniform random actions; return its statistics."""
    env.reset(seed=seed)
    team_reward, infos = 0.0, {}
    while env.agents:
        actions = {agent: int(rng.integers(env.action_space(agent).n)) for agent in env.agents}
        _, rewards, _, _, infos = env.step(actions)
        team_reward += sum(rewards.values())
    stats = {key: infos[env.possible_agents[0]][key] for key in EPISODE_STAT_KEYS}
    # The env's float32 running sum and this float64 sum agree to rounding; keep the latter.
    stats["episode_reward"] = team_reward
    return stats


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """Fixed-width table of per-episode rows plus a row of means."""
    widths = [len(title) for _, title, _ in TABLE_COLUMNS]
    header = "  ".join(title for _, title, _ in TABLE_COLUMNS)
    lines = [header, "-" * len(header)]
    for row in rows:
        cells = [
            f"{row[key]:>{width}.{decimals}f}"
            for (key, _, decimals), width in zip(TABLE_COLUMNS, widths, strict=True)
        ]
        lines.append("  ".join(cells))
    lines.append("-" * len(header))
    means = ["mean".rjust(widths[0])] + [
        f"{np.mean([row[key] for row in rows]):>{width}.2f}"
        for (key, _, _), width in zip(TABLE_COLUMNS[1:], widths[1:], strict=True)
    ]
    lines.append("  ".join(means))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Run the demo; returns the per-episode statistics (also printed)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes to roll out")
    parser.add_argument("--n-uavs", type=int, default=3, help="number of UAVs")
    parser.add_argument("--seed", type=int, default=0, help="base seed (episode k uses seed+k)")
    parser.add_argument("--out", type=Path, default=Path("demo/search_map.png"), help="PNG path")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")

    env = UAVSearchParallelEnv(n_uavs=args.n_uavs, seed=args.seed, render_mode="rgb_array")
    rng = np.random.default_rng(args.seed)
    rows = []
    for episode in range(args.episodes):
        stats = run_random_episode(env, seed=args.seed + episode, rng=rng)
        rows.append({"episode": episode, **stats})
        if episode == 0:
            # Render now: the next reset would wipe this episode's trails.
            env.render_frame(path=args.out)
    env.close()

    print(
        f"uniform random policy, {args.n_uavs} UAVs, {env.n_targets} targets, "
        f"t_limit {env.config.t_limit}, seeds {args.seed}..{args.seed + args.episodes - 1}"
    )
    print(format_table(rows))
    print(f"final map of episode 0 written to {args.out}")
    return rows


if __name__ == "__main__":
    main()
