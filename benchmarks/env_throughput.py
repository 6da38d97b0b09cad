"""Environment throughput: the batched TorchRL env vs its raw step math vs a PettingZoo loop.

    python -m benchmarks.env_throughput [--out bench_out/env_throughput.csv] [--quick] [--profile]

For every (n_uavs, num_envs) cell, measured side by side in one process:
- torchrl: `UAVSearchEnv.step_and_maybe_reset` with pre-generated uniform random actions
  (the path a TorchRL collector takes, partial resets included);
- raw: the same rules called straight from `envs.dynamics` on plain tensors (move,
  score_step, observe, and a vectorised reset of the done rows), i.e. the cost of the
  math alone, so torchrl/raw is the price of the TorchRL wrapper;
- pettingzoo (once per n_uavs, one episode at a time): `UAVSearchParallelEnv.step` in a
  Python loop, the speed of a classic single-env API.

Then one row per realism axis (SPEC §8, `REALISM_AXES`): the torchrl env on `search` with
that axis switched on as in its §8.5 preset, beside the plain `search` env in the same
run (n_uavs 3, num_envs 1024; 64 with --quick), written to `<out stem>_realism.csv`.

Each measurement warms up, then times REPEATS chunks (together at least `--min-time`
seconds, each at least `--min-steps` steps) and reports the fastest chunk, because
this 2-core machine is often shared with other jobs; a warning is printed when the
load average says it is busy. When another process holds a core, torch's default
one-thread-per-core ops stall at every parallel region (one thread waits for the
descheduled other), and large batches slow down many-fold; `--threads 1` is then far
steadier. Episodes of the random policy mostly truncate together at
t_limit, so a cell shorter than t_limit steps may miss the (rare) reset step; both
paths start from the same phase, which keeps their ratio fair.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from algos.run_folder import write_csv
from benchmarks import text_table
from envs import EnvConfig, UAVSearchEnv, UAVSearchParallelEnv, dynamics

NUM_ENVS = (1, 64, 1024, 4096)
N_UAVS = (3, 5, 50)
QUICK_NUM_ENVS = (1, 64)
QUICK_N_UAVS = (3,)
ACTION_POOL = 16  # distinct pre-generated action batches, cycled
WARMUP_STEPS = 5
REPEATS = 3  # timed chunks per measurement; the fastest is reported
CSV_COLUMNS = (
    "n_uavs",
    "num_envs",
    "torchrl_env_steps_per_s",
    "torchrl_agent_steps_per_s",
    "raw_env_steps_per_s",
    "torchrl_over_raw",
    "pettingzoo_env_steps_per_s",
    "speedup_vs_pettingzoo",
    "torchrl_steps_timed",
    "raw_steps_timed",
)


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


@dataclass
class Timing:
    steps: int
    seconds: float

    @property
    def rate(self) -> float:
        return self.steps / self.seconds


def time_loop(
    step: Callable[[int], None], min_time: float, min_steps: int, repeats: int = REPEATS
) -> Timing:
    """Call step(0), step(1), ... and return the fastest of `repeats` timed chunks.

    Each chunk lasts at least min_time / repeats seconds and min_steps calls. The best
    chunk, as in `timeit`, is the least disturbed by other processes on a shared machine.
    """
    for i in range(WARMUP_STEPS):
        step(i)
    index, best = WARMUP_STEPS, None
    for _ in range(repeats):
        steps, start = 0, time.perf_counter()
        while True:
            step(index)
            index, steps = index + 1, steps + 1
            elapsed = time.perf_counter() - start
            if elapsed >= min_time / repeats and steps >= min_steps:
                break
        if best is None or steps / elapsed > best.rate:
            best = Timing(steps, elapsed)
    assert best is not None
    return best


def random_action_pool(num_envs: int, n_uavs: int, seed: int) -> torch.Tensor:
    """`[ACTION_POOL, B, n]` uniform actions, drawn before timing so no path pays for them."""
    generator = torch.Generator().manual_seed(seed)
    shape = (ACTION_POOL, num_envs, n_uavs)
    return torch.randint(0, len(dynamics.YAW_DELTAS), shape, generator=generator)


class RawStepMath:
    """The env's step and partial reset written directly on tensors, without TorchRL.

    Mirrors `UAVSearchEnv._step` + `_reset`: move, (target walk), score, statistics,
    done flags, observation; rows that finished get a fresh world and a new observation.
    """

    def __init__(self, config: EnvConfig, num_envs: int, seed: int):
        self.config, self.num_envs = config, num_envs
        self.listed, self.determinate = config.load_targets()
        self.order = dynamics.teammate_order(config.n_uavs, torch.device("cpu"))
        self.generator = torch.Generator().manual_seed(seed)
        self.world = self._fresh_world(num_envs)

    def _fresh_world(self, batch: int) -> dict[str, torch.Tensor]:
        positions, yaw = dynamics.spawn(self.config, batch, self.generator, torch.device("cpu"))
        targets = dynamics.place_targets(
            self.listed, self.determinate, self.config, batch, self.generator
        )
        return {
            "positions": positions,
            "yaw": yaw,
            "targets": targets,
            "found": torch.zeros(batch, self.listed.shape[0], dtype=torch.bool),
            "t": torch.zeros(batch, dtype=torch.int64),
            "out_of_bounds_steps": torch.zeros(batch, dtype=torch.int64),
            "collisions": torch.zeros(batch, dtype=torch.int64),
            "episode_reward": torch.zeros(batch),
        }

    def step(self, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One step of every env; returns (observation, state, per-UAV reward)."""
        cfg, world = self.config, self.world
        positions, yaw = dynamics.move(world["positions"], world["yaw"], action, cfg)
        targets = world["targets"]
        if cfg.target_speed > 0:
            targets = dynamics.random_walk(targets, cfg, self.generator)
        outcome = dynamics.score_step(positions, targets, world["found"], cfg)
        world.update(positions=positions, yaw=yaw, targets=targets, found=outcome.found)
        world["t"].add_(1)
        world["out_of_bounds_steps"].add_(outcome.outside.sum(-1))
        world["collisions"].add_(outcome.colliding.sum(-1))
        world["episode_reward"].add_(outcome.agent_reward.sum(-1))
        terminated = outcome.found.all(dim=-1)
        done = terminated | (world["t"] >= cfg.t_limit)
        obs, state = dynamics.observe(positions, yaw, targets, outcome.found, cfg, self.order)
        rows = done.nonzero().squeeze(-1)
        if rows.numel():
            if rows.numel() == self.num_envs:
                self.world = self._fresh_world(self.num_envs)
            else:
                for key, value in self._fresh_world(rows.numel()).items():
                    self.world[key].index_copy_(0, rows, value)
            world = self.world
            obs, state = dynamics.observe(
                world["positions"], world["yaw"], world["targets"], world["found"], cfg, self.order
            )
        return obs, state, outcome.agent_reward


def measure_torchrl(config: EnvConfig, num_envs: int, seed: int, min_time: float, min_steps: int):
    env = UAVSearchEnv(num_envs=num_envs, seed=seed, config=config)
    actions = random_action_pool(num_envs, config.n_uavs, seed)
    tensordict = env.reset()

    def step(i: int) -> None:
        nonlocal tensordict
        tensordict.set(("agents", "action"), actions[i % ACTION_POOL])
        _, tensordict = env.step_and_maybe_reset(tensordict)

    return time_loop(step, min_time, min_steps)


def measure_raw(config: EnvConfig, num_envs: int, seed: int, min_time: float, min_steps: int):
    raw = RawStepMath(config, num_envs, seed)
    actions = random_action_pool(num_envs, config.n_uavs, seed)
    return time_loop(lambda i: raw.step(actions[i % ACTION_POOL]), min_time, min_steps)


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
) -> list[dict[str, float]]:
    rows = []
    for n_uavs in n_uavs_grid:
        # Corner spawn fits 144 UAVs, so every n in the grid uses the default spawn.
        config = EnvConfig.from_kwargs(n_uavs=n_uavs)
        pettingzoo = measure_pettingzoo(config, seed, min_time, min_steps)
        for num_envs in num_envs_grid:
            raw = measure_raw(config, num_envs, seed, min_time, min_steps)
            torchrl = measure_torchrl(config, num_envs, seed, min_time, min_steps)
            torchrl_rate = torchrl.rate * num_envs
            raw_rate = raw.rate * num_envs
            row = {
                "n_uavs": n_uavs,
                "num_envs": num_envs,
                "torchrl_env_steps_per_s": torchrl_rate,
                "torchrl_agent_steps_per_s": torchrl_rate * n_uavs,
                "raw_env_steps_per_s": raw_rate,
                "torchrl_over_raw": raw_rate / torchrl_rate,  # time ratio: wrapper cost
                "pettingzoo_env_steps_per_s": pettingzoo.rate,
                "speedup_vs_pettingzoo": torchrl_rate / pettingzoo.rate,
                "torchrl_steps_timed": torchrl.steps,
                "raw_steps_timed": raw.steps,
            }
            rows.append(row)
            print(text_table.row(TABLE, row), flush=True)
    return rows


def run_realism(
    num_envs: int, n_uavs: int, seed: int, min_time: float, min_steps: int
) -> list[dict[str, float]]:
    """The torchrl env's steps/s with each realism axis on, beside the plain env."""
    rows = []
    for axis, fields in REALISM_AXES.items():
        config = EnvConfig.from_kwargs(n_uavs=n_uavs, spawn="random", **fields)
        timing = measure_torchrl(config, num_envs, seed, min_time, min_steps)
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
    ("torchrl_env_steps_per_s", "torchrl env-steps/s", "{:>19,.0f}"),
    ("torchrl_agent_steps_per_s", "agent-steps/s", "{:>13,.0f}"),
    ("raw_env_steps_per_s", "raw env-steps/s", "{:>15,.0f}"),
    ("torchrl_over_raw", "torchrl/raw", "{:>11.2f}"),
    ("pettingzoo_env_steps_per_s", "pettingzoo steps/s", "{:>18,.0f}"),
    ("speedup_vs_pettingzoo", "x pettingzoo", "{:>12.1f}"),
)


def warn_if_busy() -> None:
    """Say so when other processes compete for the CPU: every rate is then a lower bound."""
    # Checked before the run starts, so the load is not this benchmark's own.
    load, cores = text_table.cpu_load()
    if load > 0.5 * cores:
        print(
            f"warning: 1-min load average {load:.1f} on {cores} cores before the run; other "
            "processes compete for the CPU, so the rates below are lower bounds"
        )


def profile_torchrl_step(num_envs: int = 4096, n_uavs: int = 3, steps: int = 100) -> None:
    """Print where one `step_and_maybe_reset` spends its time (Python calls, then torch ops)."""
    config = EnvConfig.from_kwargs(n_uavs=n_uavs)
    env = UAVSearchEnv(num_envs=num_envs, seed=0, config=config)
    actions = random_action_pool(num_envs, n_uavs, 0)
    tensordict = env.reset()

    def run(count: int) -> None:
        nonlocal tensordict
        for i in range(count):
            tensordict.set(("agents", "action"), actions[i % ACTION_POOL])
            _, tensordict = env.step_and_maybe_reset(tensordict)

    run(WARMUP_STEPS)
    profiler = cProfile.Profile()
    profiler.enable()
    run(steps)
    profiler.disable()
    text = io.StringIO()
    stats = pstats.Stats(profiler, stream=text)
    stats.sort_stats("cumulative").print_stats(r"uav_search|dynamics|common.py", 18)
    print(f"\n== cProfile, {steps} x step_and_maybe_reset, num_envs={num_envs}, n_uavs={n_uavs}")
    print("\n".join(line for line in text.getvalue().splitlines()[5:] if line.strip()))

    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        run(steps)
    print(f"\n== torch.profiler, top ops by self CPU time over {steps} steps")
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=12))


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
    parser.add_argument("--min-time", type=float, default=None, help="seconds per measurement")
    parser.add_argument("--min-steps", type=int, default=None, help="steps per measurement")
    args = parser.parse_args(argv)

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    num_envs_grid = args.num_envs or (QUICK_NUM_ENVS if args.quick else NUM_ENVS)
    n_uavs_grid = args.n_uavs or (QUICK_N_UAVS if args.quick else N_UAVS)
    min_time = args.min_time if args.min_time is not None else (0.05 if args.quick else 1.5)
    min_steps = args.min_steps if args.min_steps is not None else (2 if args.quick else 3)

    print(
        f"env throughput on {torch.get_num_threads()} torch threads (cpu), uniform random "
        f"actions, best of {REPEATS} chunks of >= {min_time / REPEATS:.2g} s and >= {min_steps} "
        "steps per measurement"
    )
    warn_if_busy()
    print(text_table.header(TABLE))
    started = time.perf_counter()
    rows = run_grid(num_envs_grid, n_uavs_grid, args.seed, min_time, min_steps)
    write_csv(args.out, CSV_COLUMNS, rows)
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
