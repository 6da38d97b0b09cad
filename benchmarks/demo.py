"""Uniform-random-policy episodes on the PettingZoo env: a stats table and a rendered map.

    python -m benchmarks.demo [--episodes 5] [--n-uavs 3] [--seed 0] [--out demo/search_map.png]
                              [--animate]

Episode k is reset with seed `seed + k` and the actions come from a numpy generator
seeded with `seed`, so the whole demo is reproducible. The PNG shows the final map of
the first episode (trails, sensor circles, found and unfound targets). `--animate` (what
`make demo` runs) also plays random actions and the `prior_seek` reference policy on the
headline `search` scenario, on the same spawn and layout, and writes them side by side as
`search_random_vs_prior_seek.gif` beside the PNG (`benchmarks.replay`).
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


def animate_search(out: Path, n_uavs: int, seed: int) -> tuple[Path, list[str]]:
    """Random actions beside `prior_seek` on `env=search`: one GIF, two panels, the same
    spawn and targets (evaluation episode 0 of run seed `seed`); returns (path, lines)."""
    from algos.training.run_folder import atomic_write_bytes
    from benchmarks.replay_run import ReplayPolicy, compose_scenario, play
    from envs.animation import SearchAnimation

    panels, lines = [], []
    for algo in ("random", "prior_seek"):
        cfg = compose_scenario(algo, "search", n_uavs, [f"seed={seed}"])
        policy = ReplayPolicy.build(cfg, "composed from conf/", device="cpu")
        result = play(policy, episodes=1)
        panels.append((result.traces[0], policy.label))
        lines.append(
            f"{policy.label}: {result.targets_found[0]}/{result.n_targets} targets in "
            f"{result.episode_length[0]} steps (mean over {result.batch} episodes: "
            f"{sum(result.targets_found) / result.batch:.2f})"
        )
    atomic_write_bytes(out, SearchAnimation(panels, cfg.env).gif_bytes())
    return out, lines


def main(argv: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Run the demo; returns the per-episode statistics (also printed)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes to roll out")
    parser.add_argument("--n-uavs", type=int, default=3, help="number of UAVs")
    parser.add_argument("--seed", type=int, default=0, help="base seed (episode k uses seed+k)")
    parser.add_argument("--out", type=Path, default=Path("demo/search_map.png"), help="PNG path")
    parser.add_argument(
        "--animate", action="store_true", help="also a GIF: random vs prior_seek on env=search"
    )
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
    if args.animate:
        path, lines = animate_search(
            args.out.parent / "search_random_vs_prior_seek.gif", args.n_uavs, args.seed
        )
        print("\nsearch scenario (random spawn), the same first episode for both policies:")
        print("\n".join(f"  {line}" for line in lines))
        print(f"animation written to {path}")
    return rows


if __name__ == "__main__":
    main()
