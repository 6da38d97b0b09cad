"""Targets found by random, the reference policies (SPEC §6) and the oracle (SPEC §9),
per scenario and n: every registry entry that does not learn.

    python -m benchmarks.reference_policies [--episodes 1000] [--out bench_out/reference_policies.csv]

Each cell is one greedy evaluation (`algos.training.evaluation.evaluate`) of `--episodes`
episodes stepped as one batch, with the same env seed for every policy (common random
numbers: every policy meets the same spawns and target layouts). Scenarios (SPEC §6):
`paper` (corner spawn, fixed layout), `search` (random spawn, fixed layout) and
`unknown` (random spawn, shifted layout), and SPEC §8.5's `noisy`, `comms`, `windy` and
`obstacles` (conf/env presets; the references steer around the obstacles' discs and
ignore the other axes, see `algos.references`), and `large` at 10 and 20 UAVs (issue 25;
prior_seek and the oracle deal the UAVs among the prior's clusters, `algos.prior_clusters`).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from algos import AlgoConfig, get_algorithm
from algos.registry import NON_LEARNERS
from algos.training.components import with_transforms
from algos.training.evaluation import evaluate
from algos.training.run_folder import write_csv
from benchmarks.report import text_table
from benchmarl_task.scenarios import scenario_fields
from envs import EnvConfig, UAVSearchEnv
from envs.uav_search import EPISODE_METRICS

POLICIES = NON_LEARNERS
SCENARIOS = {
    "paper": {"spawn": "corner"},
    "search": {"spawn": "random"},
    "unknown": {"spawn": "random", "layout": "shifted"},
    # SPEC §8.5: the realism presets, as conf/env defines them.
    **{name: scenario_fields(name) for name in ("noisy", "comms", "windy", "obstacles")},
    # Issue 25: beyond five UAVs, at its own UAV counts (SCENARIO_UAVS).
    "large": {k: v for k, v in scenario_fields("large").items() if k != "n_uavs"},
}
SCENARIO_UAVS = {"large": (10, 20)}
"""UAV counts of a scenario built for other swarm sizes than --n-uavs (3, 4, 5)."""
CSV_COLUMNS = ("scenario", "n_uavs", "algo", "episodes", "seed", *EPISODE_METRICS)
"""A cell, then every statistic the evaluation returns (the env's list, so none is missing)."""
TABLE = (
    ("scenario", "scenario", "{:<9}"),
    ("n_uavs", "n", "{:>2}"),
    *((name, name, "{:>10.2f}") for name in POLICIES),
)


def measure(algo_name: str, scenario: str, n_uavs: int, episodes: int, seed: int) -> dict:
    config = EnvConfig.from_kwargs(n_uavs=n_uavs, **SCENARIOS[scenario])
    base = UAVSearchEnv(num_envs=episodes, seed=seed, config=config)
    algo = get_algorithm(algo_name)(AlgoConfig(name=algo_name), base)
    torch.manual_seed(seed)  # the random policy draws from torch's global RNG
    metrics = evaluate(algo.make_actor(), with_transforms(base, algo), seed, config.t_limit)
    cell = {"scenario": scenario, "n_uavs": n_uavs, "algo": algo_name, "episodes": episodes}
    return {**cell, "seed": seed, **{key: round(value, 4) for key, value in metrics.items()}}


def main(argv: Sequence[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("bench_out/reference_policies.csv"))
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--n-uavs", type=int, nargs="+", default=[3, 4, 5])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    print(f"targets found, mean of {args.episodes} episodes (seed {args.seed})")
    print(text_table.header(TABLE))
    started, rows = time.perf_counter(), []
    for scenario in SCENARIOS:
        for n_uavs in SCENARIO_UAVS.get(scenario, args.n_uavs):
            cell = [measure(name, scenario, n_uavs, args.episodes, args.seed) for name in POLICIES]
            rows += cell
            line = {"scenario": scenario, "n_uavs": n_uavs}
            line.update({r["algo"]: r["targets_found"] for r in cell})
            print(text_table.row(TABLE, line), flush=True)
    write_csv(args.out, CSV_COLUMNS, rows)
    print(f"{len(rows)} cells in {time.perf_counter() - started:.0f} s; CSV written to {args.out}")
    return rows


if __name__ == "__main__":
    main()
