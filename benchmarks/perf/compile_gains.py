"""Where else torch.compile pays (issue 26): a run's greedy evaluation, per registry
entry, and each learner's gradient update, eager against compiled side by side in one
process.

    python -m benchmarks.perf.compile_gains [--algos dqn,lawnmower] [--n-uavs 3]
        [--threads 1] [--repeats 5] [--updates 30] [--seeds 3] [--quick]
        [--out bench_out/compile_gains.csv]

- evaluation: what a run does at every `eval_every` (`algos.training.evaluation.
  greedy_rollout`: the eager env of `budget.eval_episodes` rows with the algorithm's
  transforms, `t_limit` greedy steps), once with the actor as built and once with
  `torch.compile(actor)` (inductor's defaults). Calls alternate (eager, compiled, ...)
  and the fastest of `--repeats` is kept; `compile_s` is the compiled actor's first
  rollout over its timed one. `actions_equal`: both rollouts, same seed, chose the same
  action at every step of every row (the env is eager, so then the trajectories are the
  same). `net_s_per_run` is what compiling would save a default-budget run's
  evaluations (`evaluations_per_run`; the final absolute-metric episodes left out, which
  run at another batch size and would compile again) minus one compile: above 0 it pays.
- update (every learner): `StackedUpdate` over `--seeds` seeds, as a grid cell trains
  them, eager and with `compile=True` (what `compile_update=true` runs: its loss,
  `vmapped_losses` or each seed's direct loss, through `torch.compile`, so the forward
  and its backward are inductor's; clipping, Adam and the target rule stay eager). Both stacks
  start from the same weights; `max_loss_diff` is the largest difference of their
  losses over the timed updates (same batches; the weights drift apart by float error).
  Times are per stacked update (all `--seeds` seeds); `net_s_per_run` is the saving over
  a default-budget cell's updates minus one compile.
  `graphs` / `graph_breaks` are dynamo's counts for the row's compiled call (0 graphs:
  dynamo ran it all eagerly).

A row that dynamo cannot compile says so in `error` (its times are NaN). Inductor's
on-disk cache is pointed at a fresh temporary folder (unless `--warm-cache`), so
`compile_s` is what a fresh machine pays. Time it on an idle machine: each row is a ratio
of two interleaved timings, but a compile under load takes longer.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import statistics
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch
import torch._dynamo
from torch._dynamo.utils import counters

from algos.registry import ALGORITHMS, get_algorithm
from algos.training import components
from algos.training.evaluation import greedy_rollout
from algos.training.run_folder import write_csv
from algos.training.stacked import StackedUpdate, stack_batches
from benchmarks.perf.train_throughput import compose_config, parse_list
from benchmarks.report import text_table

EVAL_SEED = 7
FILL_BATCHES = 2  # collected batches (num_envs episodes each) in the update's buffer
QUICK = {"algos": ("dqn", "lawnmower"), "repeats": 2, "updates": 3}
CSV_COLUMNS = (
    "kind", "algo", "n_uavs", "threads", "batch", "eager_ms", "compiled_ms", "speedup",
    "compile_s", "calls_per_run", "net_s_per_run", "actions_equal", "max_loss_diff", "graphs", "graph_breaks", "error",
)  # fmt: skip
TABLE = (  # (column, title, format)
    ("kind", "kind", "{:<10}"),
    ("algo", "algo", "{:<11}"),
    ("n_uavs", "n", "{:>2d}"),
    ("batch", "batch", "{:>5d}"),
    ("eager_ms", "eager ms", "{:>9.2f}"),
    ("compiled_ms", "compiled ms", "{:>11.2f}"),
    ("speedup", "x eager", "{:>7.2f}"),
    ("compile_s", "compile s", "{:>9.1f}"),
    ("net_s_per_run", "net s/run", "{:>9.1f}"),
    ("actions_equal", "same actions", "{:<12}"),
    ("max_loss_diff", "loss diff", "{:>9.1e}"),
    ("graphs", "graphs", "{:>6d}"),
    ("graph_breaks", "breaks", "{:>6d}"),
    ("error", "error", "{:<30}"),
)


def evaluations_per_run(budget) -> int:
    """Evaluations of a run (frame 0, then every eval_every), as the trainer schedules."""
    return budget.total_frames // budget.eval_every + 1


def timed(call: Callable[[], Any]) -> tuple[float, Any]:
    start = time.perf_counter()
    out = call()
    return time.perf_counter() - start, out


def side_by_side(eager: Callable, compiled: Callable, repeats: int) -> tuple[float, float, float]:
    """(fastest eager s, fastest compiled s, compile s): the compiled call's first run
    less its fastest, the calls alternating so a load change hits both alike."""
    first, _ = timed(compiled)
    eager_times, compiled_times = [], []
    for _ in range(repeats):
        eager_times.append(timed(eager)[0])
        compiled_times.append(timed(compiled)[0])
    return min(eager_times), min(compiled_times), max(first - min(compiled_times), 0.0)


def row(kind: str, name: str, cfg, batch: int, calls: int, **values) -> dict[str, Any]:
    out = dict.fromkeys(CSV_COLUMNS, math.nan)
    out.update(kind=kind, algo=name, n_uavs=cfg.env.n_uavs, threads=cfg.threads,
               batch=batch, calls_per_run=calls, actions_equal="-", error="")  # fmt: skip
    out.update(values)
    out.update(graphs=counters["stats"]["unique_graphs"],
               graph_breaks=sum(counters["graph_break"].values()))  # fmt: skip
    eager, compiled = out["eager_ms"], out["compiled_ms"]
    if not math.isnan(compiled):
        out["speedup"] = round(eager / compiled, 2)
        out["net_s_per_run"] = round(calls * (eager - compiled) / 1e3 - out["compile_s"], 1)
    return out


def measure_evaluation(name: str, n_uavs: int, threads: int, repeats: int) -> dict[str, Any]:
    cfg = compose_config(f"algo={name}", f"env.n_uavs={n_uavs}", f"threads={threads}")
    device = components.resolve_device(cfg.device)
    base_env = components.make_env(cfg, cfg.budget.eval_episodes, EVAL_SEED, device)
    algo = get_algorithm(name)(cfg.algo, base_env)
    env = components.with_transforms(base_env, algo)
    actor, _, _ = components.make_policy(algo, device)
    calls = evaluations_per_run(cfg.budget)
    t_limit = cfg.env.t_limit
    torch._dynamo.reset()
    counters.clear()  # the row's graphs and breaks are this compile's
    compiled_actor = torch.compile(actor)

    def rollout(policy):
        return lambda: greedy_rollout(policy, env, EVAL_SEED, t_limit)

    try:
        eager_s, compiled_s, compile_s = side_by_side(
            rollout(actor), rollout(compiled_actor), repeats
        )
        action = ("agents", "action")
        reference = rollout(actor)().get(action)
        same = torch.equal(reference, rollout(compiled_actor)().get(action))
        if not torch.equal(reference, rollout(actor)().get(action)):
            same = "stochastic"  # eager differs from itself (random): nothing to compare
    except Exception as error:  # dynamo's failures have many types; the row reports it
        return row("evaluate", name, cfg, env.batch_size[0], calls,
                   eager_ms=1e3 * timed(rollout(actor))[0], error=type(error).__name__)  # fmt: skip
    return row("evaluate", name, cfg, env.batch_size[0], calls, eager_ms=round(1e3 * eager_s, 2),
               compiled_ms=round(1e3 * compiled_s, 2), compile_s=round(compile_s, 1),
               actions_equal=str(same))  # fmt: skip


def filled_learner(name: str, n_uavs: int, threads: int):
    """(cfg, algo, buffer, loss module, target updater, optimizer), the buffer holding
    FILL_BATCHES batches of exploration episodes."""
    cfg = compose_config(f"algo={name}", f"env.n_uavs={n_uavs}", f"threads={threads}")
    device = components.resolve_device(cfg.device)
    torch.manual_seed(cfg.seed)
    base_env = components.make_env(cfg, cfg.budget.num_envs, cfg.seed, device)
    algo = get_algorithm(name)(cfg.algo, base_env)
    env = components.with_transforms(base_env, algo)
    actor, exploration, policy = components.make_policy(algo, device)
    exploration.eps.fill_(components.epsilon_at(0, cfg))
    buffer = components.make_replay_buffer(cfg, algo, device)
    frames = cfg.budget.num_envs * cfg.env.t_limit
    collector = components.make_collector(env, policy, frames, FILL_BATCHES, device)
    for batch in collector:
        buffer.extend(components.replay_episodes(batch, algo))
    collector.shutdown()
    return (cfg, algo, buffer, *components.make_learner(cfg, algo, actor, device))


def measure_update(name: str, n_uavs: int, threads: int, updates: int, seeds: int):
    cfg, algo, buffer, loss_module, target_updater, optimizer = filled_learner(
        name, n_uavs, threads
    )
    copies = [[m] * seeds for m in (loss_module, optimizer, target_updater)]
    torch._dynamo.reset()
    counters.clear()  # the row's graphs and breaks are this compile's
    eager = StackedUpdate(algo, cfg, *copies)
    compiled = StackedUpdate(algo, cfg, *copies, compile=True)  # as `compile_update=true`
    batches = [
        stack_batches([components.sample_tensors(algo, buffer, cfg) for _ in range(seeds)])
        for _ in range(updates + 1)
    ]
    episodes = cfg.budget.total_frames // cfg.env.t_limit
    calls = int(episodes * cfg.algo.updates_per_episode)
    try:
        first, _ = timed(lambda: compiled.step(batches[0]))
        eager.step(batches[0])  # both stacks stay at the same point
        eager_times, compiled_times, diffs = [], [], []
        for batch in batches[1:]:
            t_eager, eager_losses = timed(lambda b=batch: eager.step(b))
            t_compiled, compiled_losses = timed(lambda b=batch: compiled.step(b))
            eager_times.append(t_eager)
            compiled_times.append(t_compiled)
            diffs.append(
                max(abs(a - b) for a, b in zip(eager_losses, compiled_losses, strict=True))
            )
    except Exception as error:  # dynamo's failures have many types; the row reports it
        return row("update", name, cfg, cfg.algo.batch_episodes, calls,
                   error=type(error).__name__)  # fmt: skip
    eager_ms, compiled_ms = (1e3 * statistics.median(t) for t in (eager_times, compiled_times))
    return row("update", name, cfg, cfg.algo.batch_episodes, calls,
               eager_ms=round(eager_ms, 3), compiled_ms=round(compiled_ms, 3),
               compile_s=round(max(first - compiled_ms / 1e3, 0.0), 1),
               max_loss_diff=float(max(diffs)))  # fmt: skip


def main(argv: Sequence[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algos", help=f"comma-separated (default: all {len(ALGORITHMS)})")
    parser.add_argument("--n-uavs", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1, a grid job's)")
    parser.add_argument("--repeats", type=int, help="timed evaluations per side (5)")
    parser.add_argument("--updates", type=int, help="timed updates per side (30)")
    parser.add_argument("--seeds", type=int, default=3, help="seeds stacked per update (3)")
    parser.add_argument("--quick", action="store_true", help="smoke: dqn and lawnmower, 2 / 3")
    parser.add_argument(
        "--warm-cache", action="store_true", help="keep inductor's on-disk cache (compile_s lower)"
    )
    parser.add_argument("--out", type=Path, default=Path("bench_out/compile_gains.csv"))
    args = parser.parse_args(argv)
    if not args.warm_cache:  # read by inductor at each compile: every row compiles cold
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = tempfile.mkdtemp(prefix="compile_gains_")
    algos = (
        parse_list(args.algos) if args.algos else list(QUICK["algos"] if args.quick else ALGORITHMS)
    )
    repeats = args.repeats or (QUICK["repeats"] if args.quick else 5)
    updates = args.updates or (QUICK["updates"] if args.quick else 30)
    for name in algos:
        get_algorithm(name)  # fail on a typo before anything runs
    if min(args.n_uavs, args.threads, repeats, updates, args.seeds) < 1:
        parser.error("--n-uavs, --threads, --repeats, --updates and --seeds must be >= 1")
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    torch.set_num_threads(args.threads)

    load, cores = text_table.cpu_load()
    print(f"eager vs torch.compile, {args.threads} thread(s), n_uavs {args.n_uavs}; "
          f"1-min load {load:.1f} on {cores} cores")  # fmt: skip
    print(text_table.header(TABLE), flush=True)
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        for name in algos:
            rows.append(measure_evaluation(name, args.n_uavs, args.threads, repeats))
            print(text_table.row(TABLE, rows[-1]), flush=True)
        for name in algos:
            if get_algorithm(name).learns and not get_algorithm(name).on_policy:
                rows.append(measure_update(name, args.n_uavs, args.threads, updates, args.seeds))
                print(text_table.row(TABLE, rows[-1]), flush=True)
    write_csv(args.out, CSV_COLUMNS, rows)
    print(f"{len(rows)} rows; CSV written to {args.out}")
    return rows


if __name__ == "__main__":
    main()
