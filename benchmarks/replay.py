"""Watch a policy: animated GIFs of greedy episodes from a run folder or a scenario.

    python -m benchmarks.replay RUN_DIR [--episodes 3] [--seed S] [--out DIR] [--fps 8]
    python -m benchmarks.replay --algo prior_seek --scenario search [--n-uavs 3] [--set K=V]

A run folder (`<out_dir>/<budget>/<scenario>/<algo>/n<n>/seed<s>/`) gives its config
(config.yaml) and, for a learner, its weights (checkpoint.pt); the actor is rebuilt
exactly as the trainer builds it. Non-learners (the reference policies and random) need
no checkpoint, and `--algo/--scenario` composes their config from `conf/` as
`benchmarks.train` would, without any run folder.

By default the episodes are the run's evaluation episodes: the evaluation env (batch of
`budget.eval_episodes`, seed = run seed + `EVAL_SEED_OFFSET`) is rebuilt and played
greedily as one batch, and row k is drawn as episode k, so the last frame's found count
is the evaluation's for that episode (the mean over the batch is checked against the
run's final evaluation in eval.csv). `--seed` picks another env seed. The random
policy's actions come from torch's global RNG, seeded with the env seed: its layouts are
the evaluation's, its actions are not. Bad input (no config, a learner without a
checkpoint, a checkpoint or summary of another config, an unknown algorithm or
scenario) exits with status 2 and a message naming what is missing.
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from benchmarks.replay_run import (
    ReplayError,
    ReplayPolicy,
    compose_scenario,
    load_run,
    play,
)

FOLDER_SAFE = re.compile(r"[^A-Za-z0-9_.=@,+-]")
HEADLINE_SCENARIO = "search"
"""The scenario whose runs the report animates (SPEC §6's headline)."""


def recorded_final_eval(run_dir: Path) -> tuple[int, float] | None:
    """(frames, targets_found) of the last row of the run's eval.csv, if there is one."""
    path = run_dir / "eval.csv"
    if not path.is_file():
        return None
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    return (int(rows[-1]["frames"]), float(rows[-1]["targets_found"])) if rows else None


def write_gifs(
    policy: ReplayPolicy,
    result,
    out: Path,
    episodes: int,
    fps: int,
    names: Sequence[str] | None = None,
    progress: bool = True,
) -> list[Path]:
    """Write episodes 0..episodes-1 of `result` as `out/episode<k>.gif` (or `out/names[k]`)."""
    from tqdm.auto import tqdm

    from algos.training.run_folder import atomic_write_bytes
    from envs.animation import SearchAnimation

    paths = []
    for k in tqdm(range(episodes), desc="rendering", unit="GIF", disable=not progress):
        path = out / (names[k] if names else f"episode{k}.gif")
        label = f"{policy.label}, episode {k}"
        animation = SearchAnimation([(result.traces[k], label)], policy.cfg.env)
        atomic_write_bytes(path, animation.gif_bytes(fps))
        paths.append(path)
    return paths


def replay_run(
    run_dir: str | Path,
    episodes: int = 3,
    seed: int | None = None,
    out: str | Path | None = None,
    fps: int = 8,
    device: str | None = None,
    progress: bool = True,
    names: Sequence[str] | None = None,
):
    """Replay a run folder; returns the `ReplayResult` (its `gifs` are the written files)."""
    run_dir = Path(run_dir)
    policy = load_run(run_dir, device=device)
    result = play(policy, episodes=episodes, seed=seed)
    out = Path(out) if out is not None else run_dir / "replay"
    result.gifs = write_gifs(policy, result, out, episodes, fps, names, progress)
    result.recorded = recorded_final_eval(run_dir)
    return result


def replay_scenario(
    algo: str,
    scenario: str,
    n_uavs: int | None = None,
    overrides: Sequence[str] = (),
    episodes: int = 3,
    seed: int | None = None,
    out: str | Path | None = None,
    fps: int = 8,
    device: str | None = None,
    progress: bool = True,
):
    """Replay a non-learner on a scenario preset (no run folder); returns the result."""
    cfg = compose_scenario(algo, scenario, n_uavs, overrides)
    policy = ReplayPolicy.build(cfg, source="composed from conf/", device=device)
    result = play(policy, episodes=episodes, seed=seed)
    default = Path("replays") / cfg.env.name / cfg.algo.name / f"n{cfg.env.n_uavs}"
    out = Path(out) if out is not None else default / f"seed{cfg.seed}"
    result.gifs = write_gifs(policy, result, out, episodes, fps, progress=progress)
    return result


def animate_sweep(
    sweep_dir: str | Path,
    out_dir: str | Path,
    scenario: str = HEADLINE_SCENARIO,
    fps: int = 8,
    progress: bool = True,
) -> list[Path]:
    """One GIF per algorithm and UAV count of `scenario`: its first seed's evaluation
    episode 0, as `out_dir/animations/<scenario>_<algo>_n<n>.gif`. A run that cannot be
    replayed (no checkpoint, another config) is reported and skipped, never fatal."""
    from tqdm.auto import tqdm

    sweep_dir, out = Path(sweep_dir), Path(out_dir) / "animations"
    scenario_dirs = [
        d for d in sorted(sweep_dir.glob("*")) if d.is_dir() and d.name.split("@")[0] == scenario
    ]
    runs = []
    for scenario_dir in scenario_dirs:
        for algo_dir in sorted(p for p in scenario_dir.iterdir() if p.is_dir()):
            for n_dir in sorted(algo_dir.glob("n*")):
                seeds = [s for s in n_dir.glob("seed*") if re.fullmatch(r"seed\d+", s.name)]
                if seeds:
                    first = min(seeds, key=lambda s: int(s.name[4:]))
                    stem = f"{scenario_dir.name}_{algo_dir.name}_{n_dir.name}"
                    runs.append((first, FOLDER_SAFE.sub("_", stem) + ".gif"))
    if not runs:
        print(f"[animations] no {scenario!r} runs under {sweep_dir}; nothing animated")
        return []
    written = []
    for run_dir, filename in tqdm(runs, desc="animations", unit="run", disable=not progress):
        try:
            result = replay_run(run_dir, 1, out=out, fps=fps, progress=False, names=[filename])
        except ReplayError as error:
            print(f"[animations] skipped {run_dir}: {error}", file=sys.stderr)
            continue
        written += result.gifs
    print(f"[animations] wrote {len(written)} GIF(s) to {out}")
    return written


def describe(result) -> str:
    """The per-episode lines and the check against the run's final evaluation."""
    lines = [
        f"{result.label} ({result.source}): {result.batch} episodes on env seed "
        f"{result.seed}{' (the evaluation seed)' if result.is_evaluation else ''}"
    ]
    for k, path in enumerate(result.gifs):
        lines.append(
            f"  episode {k}: {result.targets_found[k]}/{result.n_targets} targets, "
            f"{result.episode_length[k]} steps, team reward {result.episode_reward[k]:.1f}"
            f" -> {path} ({path.stat().st_size / 1e3:.0f} kB)"
        )
    mean = sum(result.targets_found) / result.batch
    lines.append(f"  mean targets found over the {result.batch} episodes: {mean:.4g}")
    if result.recorded is not None and result.is_evaluation:
        frames, found = result.recorded
        verdict = "matches" if abs(found - mean) < 1e-4 else "DIFFERS"
        if result.stochastic_actions:
            verdict = "random actions: not comparable"
        elif result.policy_frames not in (None, frames):  # an interrupted run, say
            verdict = f"the checkpoint is from frame {result.policy_frames}: not comparable"
        lines.append(f"  final evaluation in eval.csv (frame {frames}): {found:.4g} ({verdict})")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; returns 0, or 2 on bad input (the message names what is wrong)."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.replay", description=__doc__)
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("run_dir", type=Path, nargs="?", help="a run folder (config.yaml, ...)")
    parser.add_argument("--episodes", type=int, default=3, help="GIFs to write (default 3)")
    parser.add_argument("--seed", type=int, help="env seed (default: the run's evaluation seed)")
    parser.add_argument("--out", type=Path, help="output folder (default: RUN_DIR/replay)")
    parser.add_argument("--fps", type=int, default=8, help="GIF frames per second (default 8)")
    parser.add_argument("--device", help="cpu | cuda (default: the run's, when available)")
    parser.add_argument("--algo", help="without RUN_DIR: a non-learning registry entry")
    parser.add_argument("--scenario", help="without RUN_DIR: an env preset of conf/env/")
    parser.add_argument("--n-uavs", type=int, help="without RUN_DIR: env.n_uavs")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="a Hydra override"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    if args.fps < 1:
        parser.error("--fps must be >= 1")
    if (args.run_dir is None) == (args.algo is None):
        parser.error("give either a run folder or --algo NAME --scenario NAME, not both")
    scenario_only = (args.scenario, args.n_uavs, *args.set)
    if args.run_dir is not None and any(v for v in scenario_only if v is not None):
        parser.error("--scenario, --n-uavs and --set go with --algo; a run folder has its config")
    try:
        if args.run_dir is not None:
            result = replay_run(
                args.run_dir, args.episodes, args.seed, args.out, args.fps, args.device,
                progress=not args.no_progress,
            )  # fmt: skip
        else:
            result = replay_scenario(
                args.algo, args.scenario or HEADLINE_SCENARIO, args.n_uavs, args.set,
                args.episodes, args.seed, args.out, args.fps, args.device,
                progress=not args.no_progress,
            )  # fmt: skip
    except ReplayError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(describe(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
