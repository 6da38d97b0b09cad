"""What the hardware and an update cost, for `make bench-train`: the GEMM rate that stands
for the machine's peak, the floating-point operations of one reference update (so a
table can say what fraction of the peak an update reaches), and a cProfile of a call."""

from __future__ import annotations

import cProfile
import io
import pstats
import statistics
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from benchmarks.perf.update_reference import ReferenceUpdate, TensorReplay

PROFILE_TOP = 15
GEMM_SIZE = 1024  # the square float32 matmul whose rate stands for the hardware's peak
GEMM_REPEATS = 7


def gemm_gflops(repeats: int = GEMM_REPEATS) -> float:
    """Median GFLOP/s of a GEMM_SIZE^3 float32 matmul at the current torch thread count."""
    a, b = torch.randn(GEMM_SIZE, GEMM_SIZE), torch.randn(GEMM_SIZE, GEMM_SIZE)
    torch.mm(a, b)  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b)
        times.append(time.perf_counter() - start)
    return 2 * GEMM_SIZE**3 / statistics.median(times) / 1e9


def update_flops(reference: ReferenceUpdate, replay: TensorReplay) -> float:
    """Floating-point operations of one reference update (forward, backward, Adam)."""
    batch = replay.sample()
    with FlopCounterMode(display=False) as counter:
        reference.step(batch)
    return float(counter.get_total_flops())


def print_profile(call, repeats: int, title: str) -> None:
    """cProfile's top functions by own time over `repeats` calls (C ops show as built-ins)."""
    profiler = cProfile.Profile()
    profiler.enable()
    for _ in range(repeats):
        call()
    profiler.disable()
    text = io.StringIO()
    pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(PROFILE_TOP)
    lines = text.getvalue().splitlines()
    start = next(i for i, line in enumerate(lines) if "ncalls" in line)
    print(f"-- profile of the real update, {title}, {repeats} calls --")
    print("\n".join(line for line in lines[start - 2 :] if line.strip()), flush=True)
