"""Training throughput: collection frames/s and gradient updates/s of every algorithm,
each learner's update beside a minimal plain-PyTorch update of the same shapes.

    python -m benchmarks.perf.train_throughput [--algos dqn,podqn] [--n-uavs 3,5] [--threads 1 2]
        [--updates 20] [--batches 3] [--profile] [--quick] [--out bench_out/train_throughput.csv]

For each (algorithm, n_uavs) cell, with the default budget and the paper env, the
pieces are built by the trainer's own helpers (`algos.training.components`: make_env,
with_transforms, make_policy, make_replay_buffer, make_learner, make_collector,
replay_episodes), so what is timed is what `train()` runs:

- collection: one warm-up batch, then `--batches` timed batches of the exploration
  policy (num_envs whole episodes each, epsilon at its frame-0 value), each timed like
  the trainer's `collect_time`: the collector's next batch plus cutting it to the
  replay keys. Every batch goes into the replay buffer;
- updates: on that filled buffer, 3 warm-up then `--updates` timed calls of
  `components.update` (sample, then the one-seed update of `algos.training.stacked`: loss,
  backward, clip, Adam step, target rule), as in the training loop;
- the reference (`benchmarks.perf.update_reference`): the same update in plain PyTorch on
  copies of the learner's own modules and weights, sampling from the buffer's data
  pre-built as tensors. Both include sampling, so `real/ref` compares whole updates;
  the sampling alone is timed too (`components.sample_batch` vs the reference's index),
  and `compute real/ref` times both updates on one fixed, pre-sampled batch (measured,
  not whole-update minus sampling, which noise can push below zero). Real and reference calls
  alternate, so a change of machine load hits both alike;
- FLOPs: `gflop_per_update` counts the reference update's floating-point operations
  (`torch.utils.flop_counter`: the matmuls and convolutions of forward and backward,
  which the real update shares), `achieved_gflops` is that times the real update's
  rate, and `gemm_gflops` is this machine's rate on one large float32 matmul at the same
  thread count, measured in the same run: `of_gemm_peak` says how close an update
  comes to what the hardware gives a dense matmul (the small GRU matmuls of a
  recurrent update cannot reach it; the bound a faster update would hit);
- seeds side by side (`--seeds S`, default 5): `algos.training.stacked.StackedUpdate` over S
  copies of the learner, each with its own sample (what `train_seeds` runs per update);
  `stacked_updates_per_s` is per seed, and `stacked_speedup` is S real updates' time
  over one stacked update's (above 1: training the S seeds together beats one by one);
- `--set KEY=VALUE`: extra config overrides for every learner (e.g.
  `algo.batch_episodes=32` to compare at one batch size across tuned defaults);
- `--profile`: a cProfile top-15 (by own time) of the real update of every cell whose
  `real/ref` is above 1.3.

Rates are medians over the timed batches / updates, which a busy machine (other jobs
on the 2 cores) disturbs less than a mean. `s_per_1k_episodes` is the wall time 1,000
episodes of the default budget would take at these rates: 1,000 * t_limit frames of
collection plus 1,000 * algo.updates_per_episode updates (random: collection only).
The default `--threads 1` is the setting of each job in a 2-job sweep (`make reproduce`);
`--threads 1 2` measures every cell at each count.
"""

from __future__ import annotations

import argparse
import logging
import math
import statistics
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from algos.registry import ALGORITHMS, get_algorithm
from algos.training import components
from algos.training.run_folder import write_csv
from algos.training.stacked import StackedUpdate, stack_batches
from benchmarks.perf.compute_rates import GEMM_SIZE, gemm_gflops, print_profile, update_flops
from benchmarks.perf.update_reference import ReferenceUpdate, TensorReplay
from benchmarks.report import text_table
from conf.schema import register_configs

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
WARMUP_UPDATES = 3
WARMUP_BATCHES = 1
FULL = {"algos": tuple(ALGORITHMS), "n_uavs": (3, 5), "updates": 20, "batches": 3, "seeds": 5}
QUICK = {"algos": ("dqn", "podqn"), "n_uavs": (3,), "updates": 2, "batches": 1, "seeds": 2}
PROFILE_ABOVE = 1.3  # real/ref above which --profile prints where the real update's time goes
EPISODES = 1_000  # the horizon of s_per_1k_episodes
CSV_COLUMNS = (
    "algo",
    "n_uavs",
    "threads",
    "num_envs",
    "t_limit",
    "batches_timed",
    "updates_timed",
    "frames_per_s",
    "updates_per_s",
    "ref_updates_per_s",
    "real_over_ref",
    "sample_ms",
    "ref_sample_ms",
    "compute_real_over_ref",
    "stacked_seeds",
    "stacked_updates_per_s",
    "stacked_speedup",
    "gflop_per_update",
    "achieved_gflops",
    "gemm_gflops",
    "of_gemm_peak",
    "batch_episodes",
    "updates_per_episode",
    "collect_s_per_1k_episodes",
    "update_s_per_1k_episodes",
    "s_per_1k_episodes",
    "env_only_frames_per_s",
    "end_to_end_frames_per_s",
)


def compose_config(*overrides: str):
    """The typed config exactly as the CLI (`benchmarks.train`) composes it."""
    register_configs(ALGORITHMS)
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["progress=false", *overrides])
    return OmegaConf.to_object(cfg)


UPDATE_COLUMNS = CSV_COLUMNS[CSV_COLUMNS.index("updates_per_s") : CSV_COLUMNS.index("gemm_gflops")]


def measure_updates(
    algo,
    cfg,
    buffer,
    loss_module,
    target_updater,
    optimizer,
    n_updates: int,
    profile: bool,
    seeds: int = 1,
) -> dict[str, float]:
    """Median times of the real update, the reference update, each one's sampling, and
    (seeds > 1) one stacked update of `seeds` copies."""
    reference = ReferenceUpdate(algo, loss_module, cfg)
    replay = TensorReplay(buffer, algo, cfg.algo.batch_episodes, cfg.env.t_limit, cfg.seed)
    single = StackedUpdate.single(algo, cfg, loss_module, optimizer, target_updater)
    stack = StackedUpdate(
        algo, cfg, *([m] * seeds for m in (loss_module, optimizer, target_updater))
    )

    def real() -> None:
        components.update(algo, buffer, single, cfg)

    # The compute share is timed on its own (one fixed batch, no sampling) rather than as
    # update minus sampling: two independent medians subtracted went negative on a loaded
    # CI machine.
    fixed = components.one_seed(components.sample_tensors(algo, buffer, cfg))
    fixed_ref = replay.sample()

    def stacked() -> None:
        stack.step(
            stack_batches([components.sample_tensors(algo, buffer, cfg) for _ in range(seeds)])
        )

    calls = {  # in this order, round after round
        "real": real,
        "reference": lambda: reference.step(replay.sample()),
        "sample": lambda: components.sample_batch(algo, buffer, cfg),
        "ref_sample": replay.sample,
        "compute": lambda: single.step(fixed),
        "ref_compute": lambda: reference.step(fixed_ref),
        "stacked": stacked,
    }
    times = {name: [] for name in calls}
    for index in range(WARMUP_UPDATES + n_updates):
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            elapsed = time.perf_counter() - start
            if index >= WARMUP_UPDATES:
                times[name].append(elapsed)
    t = {name: statistics.median(values) for name, values in times.items()}
    gflop = update_flops(reference, replay) / 1e9
    over = t["real"] / t["reference"]
    if profile and over > PROFILE_ABOVE:
        print_profile(real, n_updates, f"{cfg.algo.name} n={cfg.env.n_uavs}: real/ref {over:.2f}")
    return {
        "updates_per_s": round(1.0 / t["real"], 2),
        "ref_updates_per_s": round(1.0 / t["reference"], 2),
        "real_over_ref": round(over, 2),
        "sample_ms": round(1e3 * t["sample"], 3),
        "ref_sample_ms": round(1e3 * t["ref_sample"], 3),
        "compute_real_over_ref": round(t["compute"] / t["ref_compute"], 2),
        "stacked_seeds": seeds,
        "stacked_updates_per_s": round(seeds / t["stacked"], 2),
        "stacked_speedup": round(seeds * t["real"] / t["stacked"], 2),
        "gflop_per_update": round(gflop, 4),
        "achieved_gflops": round(gflop / t["real"], 2),
    }


def measure_cell(
    algo_name: str,
    n_uavs: int,
    threads: int,
    n_updates: int,
    n_batches: int,
    seed: int = 0,
    profile: bool = False,
    overrides: Sequence[str] = (),
    peak_gflops: float = math.nan,
    seeds: int = 1,
) -> dict[str, Any]:
    learner_overrides = overrides if get_algorithm(algo_name).learns else ()
    cfg = compose_config(
        f"algo={algo_name}",
        f"env.n_uavs={n_uavs}",
        f"threads={threads}",
        f"seed={seed}",
        *learner_overrides,
    )
    cfg.validate()
    device = components.resolve_device(cfg.device)
    budget, t_limit = cfg.budget, cfg.env.t_limit
    torch.manual_seed(cfg.seed)

    base_env = components.make_env(cfg, budget.num_envs, cfg.seed, device)
    algo = get_algorithm(cfg.algo.name)(cfg.algo, base_env)
    env = components.with_transforms(base_env, algo, cfg.compile_env)
    actor, exploration, policy = components.make_policy(algo, device)
    frames_per_batch = budget.num_envs * t_limit
    buffer = components.make_replay_buffer(cfg, algo, device) if algo.learns else None
    loss_module, target_updater, optimizer = components.make_learner(cfg, algo, actor, device)
    collector = components.make_collector(
        env, policy, frames_per_batch, WARMUP_BATCHES + n_batches, device
    )
    if exploration is not None:
        exploration.eps.fill_(components.epsilon_at(0, cfg))

    # -- collection ----------------------------------------------------------------------
    batches = iter(collector)
    batch_times = []
    for index in range(WARMUP_BATCHES + n_batches):
        start = time.perf_counter()
        episodes = components.replay_episodes(next(batches), algo)
        elapsed = time.perf_counter() - start
        if index >= WARMUP_BATCHES:
            batch_times.append(elapsed)
        if algo.learns:
            buffer.extend(episodes)
    collector.shutdown()
    frames_per_s = frames_per_batch / statistics.median(batch_times)

    # -- gradient updates on the filled buffer, real and reference -----------------------
    rates = dict.fromkeys(UPDATE_COLUMNS, math.nan)
    if algo.learns:
        rates = measure_updates(
            algo, cfg, buffer, loss_module, target_updater, optimizer, n_updates, profile, seeds
        )
    updates_per_s = rates["updates_per_s"]

    ratio = cfg.algo.updates_per_episode if algo.learns else 0.0
    collect_s = EPISODES * t_limit / frames_per_s
    update_s = EPISODES * ratio / updates_per_s if algo.learns else 0.0
    return {
        **_shared_columns(algo_name, n_uavs, threads, budget.num_envs, cfg, n_batches),
        "updates_timed": n_updates if algo.learns else 0,
        "frames_per_s": round(frames_per_s, 1),
        **rates,
        "gemm_gflops": round(peak_gflops, 1),
        "of_gemm_peak": round(rates["achieved_gflops"] / peak_gflops, 3),
        "batch_episodes": cfg.algo.batch_episodes if algo.learns else math.nan,
        "updates_per_episode": ratio,
        "collect_s_per_1k_episodes": round(collect_s, 2),
        "update_s_per_1k_episodes": round(update_s, 2),
        "s_per_1k_episodes": round(collect_s + update_s, 2),
        "end_to_end_frames_per_s": round(EPISODES * t_limit / (collect_s + update_s), 1),
    }


def _shared_columns(algo_name, n_uavs, threads, num_envs, cfg, n_batches) -> dict[str, Any]:
    """The row's identity and the env alone on the same batch (random actions): what the
    learner's collection and updates cost on top of the simulation."""
    env = components.make_env(cfg, num_envs, cfg.seed, "cpu")
    env.rollout(cfg.env.t_limit, break_when_any_done=False)  # warm-up
    start = time.perf_counter()
    for _ in range(n_batches):
        env.rollout(cfg.env.t_limit, break_when_any_done=False)
    env_only = n_batches * num_envs * cfg.env.t_limit / (time.perf_counter() - start)
    return {
        "algo": algo_name,
        "n_uavs": n_uavs,
        "threads": threads,
        "num_envs": num_envs,
        "t_limit": cfg.env.t_limit,
        "batches_timed": n_batches,
        "env_only_frames_per_s": round(env_only, 1),
    }


def measure_on_policy_cell(
    algo_name: str, n_uavs: int, threads: int, n_batches: int, seed: int = 0,
    overrides: Sequence[str] = (),
) -> dict[str, Any]:  # fmt: skip
    """An on-policy learner's batches as `train` runs them at `budget=paper` (200 envs):
    collect num_envs x t_limit frames, then its PPO epochs
    (`algos.training.on_policy.ppo_update`), each timed."""
    from algos.training.on_policy import ppo_update

    cfg = compose_config(
        f"algo={algo_name}", f"env.n_uavs={n_uavs}", f"threads={threads}", f"seed={seed}",
        "budget=paper", *overrides,  # the scale they are built for: 200 envs per batch
    )  # fmt: skip
    cfg.validate()
    torch.manual_seed(cfg.seed)
    num_envs, t_limit = components.collection_envs(cfg), cfg.env.t_limit
    base_env = components.make_env(cfg, num_envs, cfg.seed, "cpu")
    algo = get_algorithm(cfg.algo.name)(cfg.algo, base_env)
    actor, _, policy = components.make_policy(algo, "cpu")
    loss_module, _, optimizer = components.make_learner(cfg, algo, actor, "cpu")
    # `ppo_update` reads a cell's learner and batch: the same pieces, without a run folder.
    cell = argparse.Namespace(
        cfg=cfg, loss_module=loss_module, optimizer=optimizer,
        advantage=algo.make_advantage(loss_module), rollout=None,
    )  # fmt: skip
    collector = components.make_collector(
        components.with_transforms(base_env, algo), policy, num_envs * t_limit,
        WARMUP_BATCHES + n_batches, "cpu",
    )  # fmt: skip
    collect_times, update_times, updates = [], [], 0
    batches = iter(collector)
    for index in range(WARMUP_BATCHES + n_batches):
        start = time.perf_counter()
        cell.rollout = next(batches)
        collected = time.perf_counter()
        updates = len(ppo_update(cell))
        if index >= WARMUP_BATCHES:
            collect_times.append(collected - start)
            update_times.append(time.perf_counter() - collected)
    collector.shutdown()
    frames = num_envs * t_limit
    collect_s, update_s = statistics.median(collect_times), statistics.median(update_times)
    per_1k = EPISODES * t_limit / frames
    return {
        **dict.fromkeys(CSV_COLUMNS, math.nan),
        **_shared_columns(algo_name, n_uavs, threads, num_envs, cfg, n_batches),
        "updates_timed": n_batches * updates,
        "frames_per_s": round(frames / collect_s, 1),
        "updates_per_s": round(updates / update_s, 2),
        "collect_s_per_1k_episodes": round(per_1k * collect_s, 2),
        "update_s_per_1k_episodes": round(per_1k * update_s, 2),
        "s_per_1k_episodes": round(per_1k * (collect_s + update_s), 2),
        "end_to_end_frames_per_s": round(frames / (collect_s + update_s), 1),
    }


TABLE = (  # (column, title, format)
    ("algo", "algo", "{:<11}"),
    ("n_uavs", "n_uavs", "{:>6d}"),
    ("threads", "threads", "{:>7d}"),
    ("frames_per_s", "frames/s", "{:>9,.0f}"),
    ("updates_per_s", "upd/s real", "{:>10.1f}"),
    ("ref_updates_per_s", "upd/s ref", "{:>9.1f}"),
    ("real_over_ref", "real/ref", "{:>8.2f}"),
    ("sample_ms", "sample ms", "{:>9.2f}"),
    ("ref_sample_ms", "ref sample ms", "{:>13.2f}"),
    ("compute_real_over_ref", "compute real/ref", "{:>16.2f}"),
    ("stacked_updates_per_s", "upd/s/seed stacked", "{:>18.1f}"),
    ("stacked_speedup", "stacked speed-up", "{:>16.2f}"),
    ("gflop_per_update", "GFLOP/upd", "{:>9.3f}"),
    ("achieved_gflops", "GFLOP/s", "{:>7.1f}"),
    ("of_gemm_peak", "of gemm peak", "{:>12.2f}"),
    ("s_per_1k_episodes", "s/1k episodes", "{:>13.1f}"),
    ("num_envs", "envs", "{:>5d}"),
    ("env_only_frames_per_s", "env-only frames/s", "{:>17,.0f}"),
    ("end_to_end_frames_per_s", "end-to-end frames/s", "{:>19,.0f}"),
)


def parse_list(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


def main(argv: Sequence[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algos", help=f"comma-separated (default: all {len(ALGORITHMS)})")
    parser.add_argument("--n-uavs", help="comma-separated (default: 3,5)")
    parser.add_argument(
        "--threads", type=int, nargs="+", default=[1], help="torch intra-op thread counts (1)"
    )
    parser.add_argument("--updates", type=int, help="timed updates per cell (20)")
    parser.add_argument("--batches", type=int, help="timed collection batches per cell (3)")
    parser.add_argument(
        "--profile",
        action="store_true",
        help=f"cProfile the real update where real/ref > {PROFILE_ABOVE}",
    )
    parser.add_argument(
        "--quick", action="store_true", help="smoke test: dqn,podqn, n_uavs=3, 1 batch, 2 updates"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override for every learner, e.g. algo.batch_episodes=32 (repeatable)",
    )
    parser.add_argument("--seeds", type=int, help="seeds side by side in the stacked update (5)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("bench_out/train_throughput.csv"))
    args = parser.parse_args(argv)

    # --quick changes only the defaults: an explicit option still wins.
    defaults = QUICK if args.quick else FULL
    algos = parse_list(args.algos) if args.algos else list(defaults["algos"])
    n_uavs_grid = [int(n) for n in parse_list(args.n_uavs)] if args.n_uavs else None
    n_uavs_grid = n_uavs_grid or list(defaults["n_uavs"])
    n_updates = args.updates if args.updates is not None else defaults["updates"]
    n_batches = args.batches if args.batches is not None else defaults["batches"]
    n_seeds = args.seeds if args.seeds is not None else defaults["seeds"]
    for name in algos:
        get_algorithm(name)  # fail on a typo before anything runs
    if min(*args.threads, n_updates, n_batches, n_seeds) < 1:
        parser.error("--threads, --updates, --batches and --seeds must be >= 1")
    logging.getLogger("torchrl").setLevel(logging.WARNING)

    load, cores = text_table.cpu_load()
    print(
        f"training throughput on {'/'.join(map(str, args.threads))} torch thread(s) (cpu), "
        "default budget; "
        f"median of {n_batches} batch(es) after {WARMUP_BATCHES} warm-up, and of {n_updates} "
        f"update(s) after {WARMUP_UPDATES} warm-up; 1-min load {load:.1f} on {cores} cores"
    )
    print(text_table.header(TABLE), flush=True)
    started = time.perf_counter()
    rows = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        peak = gemm_gflops()
        print(
            f"-- {threads} thread(s): {GEMM_SIZE}^3 float32 matmul at {peak:.1f} GFLOP/s",
            flush=True,
        )
        for name in algos:
            for n_uavs in n_uavs_grid:
                with warnings.catch_warnings():
                    # e.g. the parameter-less random policy
                    warnings.simplefilter("ignore", UserWarning)
                    if get_algorithm(name).on_policy:
                        rows.append(
                            measure_on_policy_cell(name, n_uavs, threads, n_batches, args.seed)
                        )
                        print(text_table.row(TABLE, rows[-1]), flush=True)
                        continue
                    row = measure_cell(
                        name,
                        n_uavs,
                        threads,
                        n_updates,
                        n_batches,
                        args.seed,
                        args.profile,
                        args.overrides,
                        peak,
                        n_seeds,
                    )
                rows.append(row)
                print(text_table.row(TABLE, row), flush=True)
    write_csv(args.out, CSV_COLUMNS, rows)
    print(f"{len(rows)} cells in {time.perf_counter() - started:.0f} s; CSV written to {args.out}")
    return rows


if __name__ == "__main__":
    main()
