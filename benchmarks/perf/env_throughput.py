"""Environment throughput: the batched TorchRL env eager and compiled, its raw step math,
and a PettingZoo loop.

    python -m benchmarks.perf.env_throughput [--out bench_out/env_throughput.csv] [--quick]
        [--no-compile] [--vectorised] [--device cuda] [--profile]

For every (n_uavs, num_envs) cell, measured side by side in one process, their timed
chunks interleaved (eager, compiled, raw, eager, ...) so a load change hits all alike:
- eager: `UAVSearchEnv.step_and_maybe_reset` with pre-generated uniform random actions
  (the path a TorchRL collector takes, partial resets included);
- compiled: the same env built with `compile=ENV_COMPILE`, i.e. TorchRL's
  `EnvBase.compile` as `compile_env=true` uses it (scalar C++ on CPU, the env's
  `INDUCTOR_OPTIONS`; `--vectorised` adds a column with inductor's vectorised default),
  warmed up by one whole episode (so the step and the reset path are compiled) before
  timing; `compile_s` is that first
  episode's extra wall time over one at the timed rate. Dynamo's cache is reset per cell
  (inductor's on-disk cache is not: a config compiled before compiles faster);
- raw: the same rules called straight from `envs.dynamics` on plain tensors (move,
  score_step, observe, and a vectorised reset of the done rows), i.e. the cost of the
  math alone, so eager/raw is the price of the TorchRL wrapper;
- pettingzoo (once per n_uavs, one episode at a time, cpu): `UAVSearchParallelEnv.step`
  in a Python loop, the speed of a classic single-env API.

Then one row per realism axis (SPEC §8, `REALISM_AXES`): the torchrl env on `search` with
that axis switched on as in its §8.5 preset, beside the plain `search` env in the same
run (n_uavs 3, num_envs 1024; 64 with --quick), written to `<out stem>_realism.csv`.

Each measurement warms up, then times REPEATS chunks (together at least `--min-time`
seconds, each at least `--min-steps` steps) and reports the fastest chunk: this 2-core
machine is often shared, and a warning is printed when the load average says so. With
another process on a core, torch's one-thread-per-core ops stall at every parallel
region and large batches slow down many-fold; `--threads 1` is then far steadier.
Episodes of the random policy mostly truncate together at t_limit, so a short cell may
miss the reset step; all paths start from the same phase, which keeps ratios fair.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from algos.training.components import ENV_COMPILE
from algos.training.run_folder import write_csv
from benchmarks.perf.step_reference import RawStepMath
from benchmarks.perf.stepping import (
    ACTION_POOL,
    REPEATS,
    Timing,
    profile_torchrl_step,
    random_action_pool,
    time_loop,
    time_loops,
    torchrl_stepper,
    warn_if_busy,
)
from benchmarks.report import text_table
from envs import EnvConfig, UAVSearchEnv, UAVSearchParallelEnv

NUM_ENVS = (1, 64, 1024, 4096)
N_UAVS = (3, 5, 20, 50)
QUICK_NUM_ENVS = (1, 64)
QUICK_N_UAVS = (3,)
CSV_COLUMNS = (
    "n_uavs",
    "num_envs",
    "device",
    "eager_env_steps_per_s",
    "compiled_env_steps_per_s",
    "compiled_over_eager",
    "compile_s",
    "compiled_agent_steps_per_s",
    "raw_env_steps_per_s",
    "eager_over_raw",
    "pettingzoo_env_steps_per_s",
    "compiled_vs_pettingzoo",
    "eager_steps_timed",
    "compiled_steps_timed",
    "raw_steps_timed",
)

VECTORISED_COLUMNS = ("vectorised_env_steps_per_s", "scalar_over_vectorised")
VECTORISED_TABLE = (
    ("vectorised_env_steps_per_s", "vectorised env-steps/s", "{:>22,.0f}"),
    ("scalar_over_vectorised", "scalar/vectorised", "{:>17.2f}"),
)


VECTORISED_COMPILE = {**ENV_COMPILE, "options": {"cpp.simdlen": None}}
"""`--vectorised`: the compiled env with inductor's own CPU default (simdlen None: the
widest vector ISA the CPU has, AVX2 here) instead of the env's scalar `INDUCTOR_OPTIONS`."""

REALISM_AXES = {
    "plain": {},
    "sensor": {"detect_prob": 0.8, "detect_falloff": 0.5, "false_alarm_prob": 0.05},
    "comms": {"comm_range": 15.0, "comm_delay": 2},
    "wind": {"wind_speed": 0.3, "wind_gust": 0.1},
    "obstacles": {"obstacles_file": "obstacles_search.csv"},
}
"""SPEC §8 axes as switched on by the noisy, comms, windy and obstacles presets; "all"
combines them. Each is measured on top of `search` (random spawn)."""
REALISM_AXES["all"] = {k: v for axis in REALISM_AXES.values() for k, v in axis.items()}
REALISM_COLUMNS = (
    "axis",
    "n_uavs",
    "num_envs",
    "env_steps_per_s",
    "relative_to_plain",
    "steps_timed",
)
REALISM_TABLE = (
    ("axis", "axis", "{:<9}"),
    ("num_envs", "num_envs", "{:>8d}"),
    ("env_steps_per_s", "torchrl env-steps/s", "{:>19,.0f}"),
    ("relative_to_plain", "x plain", "{:>7.2f}"),
)


def measure_cell(
    config: EnvConfig,
    num_envs: int,
    seed: int,
    min_time,
    min_steps,
    compile_env,
    device,
    vectorised: bool = False,
) -> tuple[dict[str, Timing], float]:
    """Fastest chunks of eager (and compiled, and with `vectorised` inductor's default
    vectorised C++) env and raw math; the compile time in s."""
    actions = random_action_pool(num_envs, config.n_uavs, seed, device)
    make = {"num_envs": num_envs, "seed": seed, "config": config, "device": device}
    steps = {"eager": torchrl_stepper(UAVSearchEnv(**make), actions)}
    first_episode = float("nan")
    episode = config.t_limit + 1
    variants = {"compiled": ENV_COMPILE} if compile_env else {}
    if compile_env and vectorised:
        variants["vectorised"] = VECTORISED_COMPILE
    if variants:
        torch._dynamo.reset()  # a fresh cache per cell: dynamo keeps 8 entries per code
    for name, compile_kwargs in variants.items():
        steps[name] = torchrl_stepper(UAVSearchEnv(**make, compile=compile_kwargs), actions)
        # One whole episode, so the compiled step and reset path are built before timing.
        start = time.perf_counter()
        for i in range(episode):
            steps[name](i)
        if name == "compiled":
            first_episode = time.perf_counter() - start
    raw = RawStepMath(config, num_envs, seed, device)
    steps["raw"] = lambda i: raw.step(actions[i % ACTION_POOL])
    timings = time_loops(steps, min_time, min_steps)
    # The first episode's extra time over an episode at the compiled env's timed rate.
    compile_s = first_episode - episode / timings["compiled"].rate if compile_env else first_episode
    return timings, compile_s


def measure_pettingzoo(config: EnvConfig, seed: int, min_time: float, min_steps: int):
    env = UAVSearchParallelEnv(config=config, seed=seed)
    rng = np.random.default_rng(seed)
    pool = [
        dict(zip(env.possible_agents, rng.integers(0, 3, config.n_uavs).tolist(), strict=True))
        for _ in range(ACTION_POOL)
    ]
    env.reset(seed=seed)

    def step(i: int) -> None:
        if not env.agents:  # a Python loop has to reset by hand; that is part of its cost
            env.reset()
        env.step(pool[i % ACTION_POOL])

    return time_loop(step, min_time, min_steps)


def run_grid(
    num_envs_grid: Sequence[int],
    n_uavs_grid: Sequence[int],
    seed: int,
    min_time: float,
    min_steps: int,
    compile_env: bool = True,
    device: str = "cpu",
    vectorised: bool = False,
) -> list[dict[str, float]]:
    rows = []
    for n_uavs in n_uavs_grid:
        # Corner spawn fits 144 UAVs, so every n in the grid uses the default spawn.
        config = EnvConfig.from_kwargs(n_uavs=n_uavs)
        pettingzoo = measure_pettingzoo(config, seed, min_time, min_steps)
        for num_envs in num_envs_grid:
            timings, compile_s = measure_cell(
                config, num_envs, seed, min_time, min_steps, compile_env, device, vectorised
            )
            rate = {name: timing.rate * num_envs for name, timing in timings.items()}
            compiled = rate.get("compiled", float("nan"))
            row = {
                "n_uavs": n_uavs,
                "num_envs": num_envs,
                "device": device,
                "eager_env_steps_per_s": rate["eager"],
                "compiled_env_steps_per_s": compiled,
                "compiled_over_eager": compiled / rate["eager"],
                "compile_s": compile_s,
                "compiled_agent_steps_per_s": compiled * n_uavs,
                "raw_env_steps_per_s": rate["raw"],
                "eager_over_raw": rate["raw"] / rate["eager"],  # time ratio: wrapper cost
                "pettingzoo_env_steps_per_s": pettingzoo.rate,
                "compiled_vs_pettingzoo": compiled / pettingzoo.rate,
                "eager_steps_timed": timings["eager"].steps,
                "compiled_steps_timed": timings["compiled"].steps if compile_env else 0,
                "raw_steps_timed": timings["raw"].steps,
            }
            if vectorised:
                row["vectorised_env_steps_per_s"] = rate["vectorised"]
                row["scalar_over_vectorised"] = compiled / rate["vectorised"]
            rows.append(row)
            print(text_table.row(grid_columns(vectorised)[0], row), flush=True)
    return rows


def run_realism(
    num_envs: int, n_uavs: int, seed: int, min_time: float, min_steps: int
) -> list[dict[str, float]]:
    """The torchrl env's steps/s with each realism axis on, beside the plain env: their
    chunks interleaved (`time_loops`), so every axis is timed under the same load."""
    actions = random_action_pool(num_envs, n_uavs, seed)
    steppers = {
        axis: torchrl_stepper(
            UAVSearchEnv(
                num_envs=num_envs,
                seed=seed,
                config=EnvConfig.from_kwargs(n_uavs=n_uavs, spawn="random", **fields),
            ),
            actions,
        )
        for axis, fields in REALISM_AXES.items()
    }
    timings = time_loops(steppers, min_time, min_steps)
    rows = []
    for axis, timing in timings.items():
        rate = timing.rate * num_envs
        plain = rows[0]["env_steps_per_s"] if rows else rate
        row = {
            "axis": axis,
            "n_uavs": n_uavs,
            "num_envs": num_envs,
            "env_steps_per_s": rate,
            "relative_to_plain": rate / plain,
            "steps_timed": timing.steps,
        }
        rows.append(row)
        print(text_table.row(REALISM_TABLE, row), flush=True)
    return rows


TABLE = (  # (column, title, format)
    ("n_uavs", "n_uavs", "{:>6d}"),
    ("num_envs", "num_envs", "{:>8d}"),
    ("eager_env_steps_per_s", "eager env-steps/s", "{:>17,.0f}"),
    ("compiled_env_steps_per_s", "compiled env-steps/s", "{:>20,.0f}"),
    ("compiled_over_eager", "compiled/eager", "{:>14.2f}"),
    ("compile_s", "compile s", "{:>9.1f}"),
    ("raw_env_steps_per_s", "raw env-steps/s", "{:>15,.0f}"),
    ("eager_over_raw", "eager/raw", "{:>9.2f}"),
    ("pettingzoo_env_steps_per_s", "pettingzoo steps/s", "{:>18,.0f}"),
    ("compiled_vs_pettingzoo", "compiled x pettingzoo", "{:>21.1f}"),
)


def grid_columns(vectorised: bool) -> tuple[tuple, tuple[str, ...]]:
    """The printed table and the CSV columns of a grid, with `--vectorised`'s or not."""
    if vectorised:
        return TABLE + VECTORISED_TABLE, CSV_COLUMNS + VECTORISED_COLUMNS
    return TABLE, CSV_COLUMNS


def main(argv: Sequence[str] | None = None) -> list[dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("bench_out/env_throughput.csv"))
    parser.add_argument("--quick", action="store_true", help="tiny grid and timings (CI smoke)")
    parser.add_argument("--profile", action="store_true", help="profile num_envs=4096, n_uavs=3")
    parser.add_argument("--num-envs", type=int, nargs="+", help=f"grid of B (default {NUM_ENVS})")
    parser.add_argument("--n-uavs", type=int, nargs="+", help=f"grid of n (default {N_UAVS})")
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch intra-op threads (default: torch's own choice, one per core)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--no-compile", action="store_true", help="skip the compiled env (no compile time)"
    )
    parser.add_argument(
        "--vectorised",
        action="store_true",
        help="also time the compiled env with inductor's default vectorised C++ (not the "
        "env's scalar INDUCTOR_OPTIONS), interleaved with the others",
    )
    parser.add_argument("--device", default="cpu", help="cpu | cuda (envs and raw math)")
    parser.add_argument("--min-time", type=float, default=None, help="seconds per measurement")
    parser.add_argument("--min-steps", type=int, default=None, help="steps per measurement")
    args = parser.parse_args(argv)
    if args.vectorised and args.no_compile:
        parser.error("--vectorised times a second compiled env; it cannot go with --no-compile")
    table, csv_columns = grid_columns(args.vectorised)

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    num_envs_grid = args.num_envs or (QUICK_NUM_ENVS if args.quick else NUM_ENVS)
    n_uavs_grid = args.n_uavs or (QUICK_N_UAVS if args.quick else N_UAVS)
    min_time = args.min_time if args.min_time is not None else (0.05 if args.quick else 1.5)
    min_steps = args.min_steps if args.min_steps is not None else (2 if args.quick else 3)

    print(
        f"env throughput on {torch.get_num_threads()} torch threads ({args.device}), uniform random "
        f"actions, best of {REPEATS} chunks of >= {min_time / REPEATS:.2g} s and >= {min_steps} "
        "steps per measurement"
    )
    warn_if_busy()
    print(text_table.header(table))
    started = time.perf_counter()
    rows = run_grid(
        num_envs_grid,
        n_uavs_grid,
        args.seed,
        min_time,
        min_steps,
        compile_env=not args.no_compile,
        device=args.device,
        vectorised=args.vectorised,
    )
    write_csv(args.out, csv_columns, rows)
    print(f"{len(rows)} cells in {time.perf_counter() - started:.0f} s; CSV written to {args.out}")
    realism_out = args.out.with_name(f"{args.out.stem}_realism.csv")
    realism_envs = QUICK_NUM_ENVS[-1] if args.quick else 1024
    print(f"\nrealism axes (SPEC §8) on search, n_uavs=3, num_envs={realism_envs}")
    print(text_table.header(REALISM_TABLE))
    realism_rows = run_realism(realism_envs, 3, args.seed, min_time, min_steps)
    write_csv(realism_out, REALISM_COLUMNS, realism_rows)
    print(f"CSV written to {realism_out}")
    if args.profile:
        profile_torchrl_step()
    return rows


if __name__ == "__main__":
    main()
