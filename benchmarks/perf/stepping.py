"""The timing primitives every throughput benchmark shares: pooled random actions, one
TorchRL env step as a callable, interleaved best-of-N chunks (`time_loops`), a busy-machine
warning, and a profile of one env step.

Timing takes the fastest of REPEATS chunks, as `timeit` does: on a shared 2-core machine
the least disturbed chunk is the closest to the code's own cost, and interleaving the
chunks of the paths compared (a, b, a, b, ...) exposes each to the same load.
"""

from __future__ import annotations

import cProfile
import io
import pstats
import time
from collections.abc import Callable
from dataclasses import dataclass

import torch

from benchmarks.report import text_table
from envs import EnvConfig, UAVSearchEnv, dynamics

ACTION_POOL = 16  # distinct pre-generated action batches, cycled
WARMUP_STEPS = 5
REPEATS = 3  # timed chunks per measurement; the fastest is reported


@dataclass
class Timing:
    steps: int
    seconds: float

    @property
    def rate(self) -> float:
        return self.steps / self.seconds


def time_loops(
    steps: dict[str, Callable[[int], None]], min_time: float, min_steps: int, repeats=REPEATS
) -> dict[str, Timing]:
    """For each named step function, call it 0, 1, 2, ... and return its fastest chunk.

    Chunks of the functions alternate (a, b, a, b, ...), so each side sees the same load.
    Each chunk lasts at least min_time / repeats seconds and min_steps calls. The best
    chunk, as in `timeit`, is the least disturbed by other processes on a shared machine.
    """
    index = dict.fromkeys(steps, WARMUP_STEPS)
    for step in steps.values():
        for i in range(WARMUP_STEPS):
            step(i)
    best: dict[str, Timing] = {}
    for _ in range(repeats):
        for name, step in steps.items():
            count, start = 0, time.perf_counter()
            while True:
                step(index[name])
                index[name], count = index[name] + 1, count + 1
                elapsed = time.perf_counter() - start
                if elapsed >= min_time / repeats and count >= min_steps:
                    break
            if name not in best or count / elapsed > best[name].rate:
                best[name] = Timing(count, elapsed)
    return best


def time_loop(
    step: Callable[[int], None], min_time: float, min_steps: int, repeats: int = REPEATS
) -> Timing:
    """`time_loops` of one function."""
    return time_loops({"step": step}, min_time, min_steps, repeats)["step"]


def random_action_pool(num_envs: int, n_uavs: int, seed: int, device="cpu") -> torch.Tensor:
    """`[ACTION_POOL, B, n]` uniform actions, drawn before timing so no path pays for them."""
    generator = torch.Generator().manual_seed(seed)
    shape = (ACTION_POOL, num_envs, n_uavs)
    return torch.randint(0, len(dynamics.YAW_DELTAS), shape, generator=generator).to(device)


def torchrl_stepper(env: UAVSearchEnv, actions: torch.Tensor) -> Callable[[int], None]:
    """step(i): one `step_and_maybe_reset` of `env` with the i-th pooled action batch."""
    tensordict = env.reset()

    def step(i: int) -> None:
        nonlocal tensordict
        tensordict.set(("agents", "action"), actions[i % ACTION_POOL])
        _, tensordict = env.step_and_maybe_reset(tensordict)

    return step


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
