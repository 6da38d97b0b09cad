"""How every cost grows with the swarm (issue 25): env speed and memory against n and
num_envs, each learner's update time and memory against n, with fitted exponents.

    python -m benchmarks.perf.scale_costs [--n-uavs 3 5 10 20 50 100] [--num-envs 1 16 256 1024 4096]
        [--env-num-envs 256] [--env-n-uavs 10] [--algos dqn,...] [--threads 1] [--quick]
        [--out results/bench_scale]

Each point runs in a process of its own (`--point env|update`), so its peak resident
memory (`ru_maxrss`) is that point's alone; `growth_mib` is the peak minus the process's
resident memory after its imports (torch, tensordict, torchrl: the same for every point).
The parent runs the points one after another and collects the JSON line each prints:

- env: `step_and_maybe_reset` of the eager `UAVSearchEnv` (env=paper, corner spawn: the
  only spawn that places 100 UAVs on a 50 x 50 map) with uniform random actions, the
  fastest of REPEATS chunks as in `benchmarks.perf.stepping`; `us_per_step` is one
  batched step's wall time, `env_steps_per_s` = num_envs / that time;
- update: one learner's `components.update` (sample, loss, backward, clip, Adam step)
  plus its target step, as the trainer runs it, at the default budget on env=paper with n
  UAVs, on a buffer filled by the exploration policy; the median of `--updates` timed
  calls after 3 warm-up calls.

The fitted exponent of a curve is the least-squares slope of log(cost) against log(n)
(or log(num_envs)), over all its points and over its last three (the large-n tail, where
a pairwise O(n^2) term would show as a slope near 2). It writes `scale_env.csv`,
`scale_updates.csv`, `scale_exponents.csv` and `scale_costs.png` (log-log).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

N_UAVS = (3, 5, 10, 20, 50, 100)
NUM_ENVS = (1, 16, 256, 1024, 4096)
ENV_NUM_ENVS = 256  # the env-vs-n curve's batch
ENV_N_UAVS = 10  # the env-vs-num_envs curve's swarm
WARMUP_UPDATES = 3
UPDATE_BUFFER_EPISODES = 64
"""Replay capacity of an update point (>= every learner's batch_episodes, 32 at most)."""
TAIL_POINTS = 3
ENV_COLUMNS = (
    "curve",
    "n_uavs",
    "num_envs",
    "us_per_step",
    "env_steps_per_s",
    "peak_mib",
    "growth_mib",
)
UPDATE_COLUMNS = (
    "algo",
    "n_uavs",
    "batch_episodes",
    "ms_per_update",
    "peak_mib",
    "growth_mib",
    "error",
)
EXPONENT_COLUMNS = ("curve", "cost", "against", "points", "exponent_all", "exponent_tail")


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux


# -- one point, in its own process ---------------------------------------------------------


def env_point(n_uavs: int, num_envs: int, min_time: float, seed: int) -> dict:
    from benchmarks.perf.stepping import random_action_pool, time_loop, torchrl_stepper
    from envs import EnvConfig, UAVSearchEnv

    baseline = _rss_mib()
    config = EnvConfig.from_kwargs(n_uavs=n_uavs, spawn="corner")
    env = UAVSearchEnv(num_envs=num_envs, seed=seed, config=config)
    step = torchrl_stepper(env, random_action_pool(num_envs, n_uavs, seed))
    timing = time_loop(step, min_time=min_time, min_steps=3)
    seconds = timing.seconds / timing.steps
    return {
        "n_uavs": n_uavs,
        "num_envs": num_envs,
        "us_per_step": round(1e6 * seconds, 2),
        "env_steps_per_s": round(num_envs / seconds, 1),
        "peak_mib": round(_rss_mib(), 1),
        "growth_mib": round(_rss_mib() - baseline, 1),
    }


def update_point(algo_name: str, n_uavs: int, n_updates: int, seed: int) -> dict:
    import torch

    from algos import get_algorithm
    from algos.training import components
    from algos.training.stacked import StackedUpdate
    from benchmarks.perf.train_throughput import compose_config

    baseline = _rss_mib()
    # The replay buffer holds just the episodes collected here: at the default 3000
    # episodes its slots grow as n x obs_dim = n (4n + 3m), and at n = 100 one allocation
    # is ~30 GB; the update's own cost is what this curve is for.
    buffer = f"algo.buffer_episodes={UPDATE_BUFFER_EPISODES}"
    cfg = compose_config(
        f"algo={algo_name}", "env=paper", f"env.n_uavs={n_uavs}", f"seed={seed}", buffer
    )
    cfg.validate()
    torch.manual_seed(seed)
    device = components.resolve_device(cfg.device)
    base_env = components.make_env(cfg, cfg.budget.num_envs, seed, device)
    algo = get_algorithm(cfg.algo.name)(cfg.algo, base_env)
    env = components.with_transforms(base_env, algo)
    actor, exploration, policy = components.make_policy(algo, device)
    buffer = components.make_replay_buffer(cfg, algo, device)
    loss_module, target_updater, optimizer = components.make_learner(cfg, algo, actor, device)
    frames = cfg.budget.num_envs * cfg.env.t_limit
    batches = -(-UPDATE_BUFFER_EPISODES // cfg.budget.num_envs)  # fill it
    collector = components.make_collector(env, policy, frames, batches, device)
    exploration.eps.fill_(components.epsilon_at(0, cfg))
    for batch in collector:
        buffer.extend(components.replay_episodes(batch, algo))
    collector.shutdown()
    stack = StackedUpdate.single(algo, cfg, loss_module, optimizer, target_updater)
    times = []
    for index in range(WARMUP_UPDATES + n_updates):
        start = time.perf_counter()
        components.update(algo, buffer, stack, cfg)
        if index >= WARMUP_UPDATES:
            times.append(time.perf_counter() - start)
    return {
        "algo": algo_name,
        "n_uavs": n_uavs,
        "batch_episodes": cfg.algo.batch_episodes,
        "ms_per_update": round(1e3 * statistics.median(times), 3),
        "peak_mib": round(_rss_mib(), 1),
        "growth_mib": round(_rss_mib() - baseline, 1),
    }


# -- the parent: points in turn, then fits, CSVs and the figure ----------------------------


def run_point(arguments: list[str], threads: int) -> dict:
    command = [
        sys.executable,
        "-m",
        "benchmarks.perf.scale_costs",
        "--threads",
        str(threads),
        *arguments,
    ]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(arguments)} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def exponent(xs: Sequence[float], ys: Sequence[float]) -> float:
    """Least-squares slope of log(y) on log(x); NaN with fewer than two points."""
    if len(xs) < 2:
        return float("nan")
    return round(float(np.polyfit(np.log(xs), np.log(ys), 1)[0]), 3)


def fits(rows: list[dict], curve: str, cost: str, against: str) -> dict:
    xs = [row[against] for row in rows]
    ys = [max(row[cost], 1e-9) for row in rows]
    return {
        "curve": curve,
        "cost": cost,
        "against": against,
        "points": len(rows),
        "exponent_all": exponent(xs, ys),
        "exponent_tail": exponent(xs[-TAIL_POINTS:], ys[-TAIL_POINTS:]),
    }


def plot(env_rows: list[dict], update_rows: list[dict], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(14, 4))
    FigureCanvasAgg(figure)
    axes = figure.subplots(1, 3)
    env_rows = [r for r in env_rows if not r.get("error")]
    update_rows = [r for r in update_rows if not r.get("error")]
    by_n = [r for r in env_rows if r["curve"] == "env_vs_n"]
    by_b = [r for r in env_rows if r["curve"] == "env_vs_num_envs"]
    panels = (  # (axis, rows, x key, speed key and its label, title)
        (axes[0], by_n, "n_uavs", "us_per_step", "step time (us)", "UAVs"),
        (axes[1], by_b, "num_envs", "env_steps_per_s", "env-steps/s", "num_envs"),
    )
    for ax, rows, x, speed, label, xlabel in panels:
        xs = [r[x] for r in rows]
        ax.plot(xs, [r[speed] for r in rows], "o-", label=label)
        ax.plot(xs, [r["growth_mib"] for r in rows], "s--", label="memory growth (MiB)")
        ax.set(xlabel=xlabel)
    axes[0].set(title=f"env, num_envs={by_n[0]['num_envs'] if by_n else '?'}")
    axes[1].set(title=f"env, {by_b[0]['n_uavs'] if by_b else '?'} UAVs")
    for algo in dict.fromkeys(r["algo"] for r in update_rows):
        mine = [r for r in update_rows if r["algo"] == algo]
        axes[2].plot(
            [r["n_uavs"] for r in mine], [r["ms_per_update"] for r in mine], "o-", label=algo
        )
    axes[2].set(title="one gradient update (ms)", xlabel="UAVs")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def sweep(args) -> tuple[list[dict], list[dict], list[dict]]:
    from tqdm import tqdm

    from algos.registry import Q_LEARNERS  # the stacked TD update's cost

    algos = args.algos or list(Q_LEARNERS)
    env = ["--point", "env", "--min-time", str(args.min_time)]
    jobs = [  # (row identity, the point's arguments)
        ({"curve": "env_vs_n", "n_uavs": n, "num_envs": args.env_num_envs}, env)
        for n in args.n_uavs
    ]
    jobs += [
        ({"curve": "env_vs_num_envs", "n_uavs": args.env_n_uavs, "num_envs": b}, env)
        for b in args.num_envs
    ]
    update = ["--point", "update", "--updates", str(args.updates)]
    jobs += [({"algo": a, "n_uavs": n}, [*update, "--algo", a]) for a in algos for n in args.n_uavs]
    env_rows, update_rows = [], []
    for identity, arguments in tqdm(jobs, desc="scale points", disable=not sys.stderr.isatty()):
        where = ["--n", str(identity["n_uavs"])]
        where += ["--num-envs", str(identity["num_envs"])] if "num_envs" in identity else []
        row = {**identity, **run_point([*arguments, *where], args.threads)}
        (update_rows if "algo" in identity else env_rows).append(row)
    measured = [r for r in env_rows if not r.get("error")]
    exponents = [
        fits([r for r in measured if r["curve"] == curve], curve, cost, against)
        for curve, against in (("env_vs_n", "n_uavs"), ("env_vs_num_envs", "num_envs"))
        for cost in ("us_per_step", "growth_mib")
    ]
    for algo in algos:
        mine = [r for r in update_rows if r["algo"] == algo and not r.get("error")]
        exponents += [
            fits(mine, f"update_{algo}", cost, "n_uavs") for cost in ("ms_per_update", "growth_mib")
        ]
    return env_rows, update_rows, exponents


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.perf.scale_costs", description=__doc__
    )
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--point", choices=("env", "update"), help=argparse.SUPPRESS)
    parser.add_argument("--n", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--algo", help=argparse.SUPPRESS)
    parser.add_argument("--n-uavs", type=int, nargs="+", default=list(N_UAVS))
    parser.add_argument("--num-envs", type=int, nargs="+", default=list(NUM_ENVS))
    parser.add_argument(
        "--env-num-envs", type=int, default=ENV_NUM_ENVS, help="batch of the env-vs-n curve"
    )
    parser.add_argument(
        "--env-n-uavs", type=int, default=ENV_N_UAVS, help="UAVs of the env-vs-num_envs curve"
    )
    parser.add_argument(
        "--algos",
        type=lambda text: [a for a in text.split(",") if a],
        help="default: every learner",
    )
    parser.add_argument("--updates", type=int, default=10, help="timed updates per point")
    parser.add_argument("--min-time", type=float, default=1.0, help="seconds per env point")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="a tiny sweep (CI)")
    parser.add_argument("--out", type=Path, default=Path("bench_out/scale"))
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    if args.point == "env":
        print(json.dumps(env_point(args.n, args.num_envs[0], args.min_time, args.seed)))
        return 0
    if args.point == "update":
        print(json.dumps(update_point(args.algo, args.n, args.updates, args.seed)))
        return 0
    if args.quick:
        args.n_uavs, args.num_envs, args.env_num_envs, args.env_n_uavs = [3, 5], [1, 8], 8, 3
        args.algos, args.updates, args.min_time = args.algos or ["dqn"], 2, 0.05

    from algos.training.run_folder import write_csv
    from benchmarks.report import text_table

    started = time.perf_counter()
    env_rows, update_rows, exponents = sweep(args)
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(args.out / "scale_env.csv", ENV_COLUMNS, env_rows)
    write_csv(args.out / "scale_updates.csv", UPDATE_COLUMNS, update_rows)
    write_csv(args.out / "scale_exponents.csv", EXPONENT_COLUMNS, exponents)
    plot(env_rows, update_rows, args.out / "scale_costs.png")
    for title, columns, rows in (
        ("env", ENV_COLUMNS, env_rows),
        ("updates", UPDATE_COLUMNS, update_rows),
        ("fitted exponents", EXPONENT_COLUMNS, exponents),
    ):
        table = tuple((c, c, "{:>14}") for c in columns)
        print(f"\n{title} ({args.threads} thread(s))")
        print(text_table.header(table))
        for row in rows:
            print(text_table.row(table, {c: row.get(c, "") for c in columns}))
    print(
        f"\n{len(env_rows) + len(update_rows)} points in {time.perf_counter() - started:.0f} s; written to {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
