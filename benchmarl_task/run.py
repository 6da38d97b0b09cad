"""Train one BenchMARL experiment on a UAV search scenario; evaluate and record it our way.

    .venv-benchmarl/bin/python -m benchmarl_task.run --algorithm mappo --scenario search \
        --n-uavs 3 --seed 0 --frames 20000 --out runs/benchmarl

writes `<out>/<scenario>/benchmarl_<algorithm>/n<k>/seed<s>/` in the run-folder format of
`algos.training.run_folder` (see `benchmarl_task.outputs`), so `benchmarks.report <out>` (main venv)
tables and plots it beside our algorithms. The experiment is BenchMARL's own
(`Experiment.run()`: its collector, losses, optimisers, exploration schedule), built
from BenchMARL's default YAML configs (algorithm, MLP model, base experiment) with:

- the budget: `--frames` in total, `--num-envs` batched envs, `--frames-per-batch`
  frames per iteration; off-policy algorithms keep BenchMARL's optimizer steps per
  collected frame (1000 per 6000) and a replay memory of at most the whole run;
- CPU (or `--device`), no loggers, no BenchMARL evaluation, json, rendering or
  checkpoints (its scratch folder is a temporary directory, removed at the end);
- `--set section.key=value` overrides (sections `experiment`, `algo`, `model`, `env`;
  values parsed as YAML), which also name the folder like our Hydra variants do
  (`benchmarl_mappo@experiment.lr=0.0003`).

Evaluation is ours (`benchmarl_task.evaluation`): 20 greedy episodes on BenchMARL's test
env reseeded with seed + 1_000_003 at every evaluation, at frame 0, every `--eval-every`
frames and at the end, so the layouts are the ones our algorithms are evaluated on.
`wall_time_s` counts collection and training, not evaluation, as our trainer does.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
import yaml
from benchmarl.algorithms import algorithm_config_registry
from benchmarl.experiment import Callback, Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential

from benchmarl_task.evaluation import EVAL_EPISODES, EVAL_SEED_OFFSET, evaluate
from benchmarl_task.outputs import RunFolder, summary_metrics, versions
from benchmarl_task.scenarios import env_config_dict, scenario_names
from benchmarl_task.task import GROUP, make_task
from conf.run_identity import fingerprint, folder_variant

# BenchMARL's algorithms for discrete actions (MADDPG and IDDPG are continuous only).
ALGORITHMS = tuple(
    name for name, config in algorithm_config_registry.items() if config.supports_discrete_actions()
)
LABEL_PREFIX = "benchmarl_"
SECTIONS = ("experiment", "algo", "model", "env")
# BenchMARL's base_experiment.yaml runs 1000 optimizer steps per 6000 collected frames.
OFF_POLICY_STEPS_PER_FRAME = 1000 / 6000
# Experiment fields that say where or how results are shown, never what they are.
PRESENTATION_FIELDS = ("sampling_device", "train_device", "buffer_device", "save_folder")


def plain(value: Any) -> Any:
    """A config value as YAML/JSON-safe data (classes by dotted name, tuples as lists)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def parse_overrides(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    """["experiment.lr=3e-4", "env.sensor_range=5"] -> {"experiment": {"lr": 3e-4}, ...}."""
    parsed: dict[str, dict[str, Any]] = {section: {} for section in SECTIONS}
    for item in items:
        key, sep, text = item.partition("=")
        section, dot, field = key.partition(".")
        if not sep or not dot or section not in SECTIONS or not field:
            raise ValueError(
                f"--set takes section.key=value with section in {SECTIONS}, got {item!r}"
            )
        parsed[section][field] = parse_value(text)
    return parsed


def parse_value(text: str) -> Any:
    """A --set value: '3e-4' -> 0.0003 (YAML 1.1 reads it as a string), else YAML."""
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return yaml.safe_load(text)


def replace_fields(config: Any, overrides: dict[str, Any], what: str) -> Any:
    known = {f.name for f in dataclasses.fields(config)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown {what} field(s) {unknown}; known: {sorted(known)}")
    return dataclasses.replace(config, **overrides)


def experiment_config(args, on_policy: bool, t_limit: int, overrides: dict[str, Any]):
    """BenchMARL's base experiment config at our budget, with no outputs of its own."""
    frames_per_batch = args.frames_per_batch or args.num_envs * t_limit
    config = ExperimentConfig.get_from_yaml()
    config = dataclasses.replace(
        config,
        sampling_device=args.device,
        train_device=args.device,
        buffer_device=args.device,
        max_n_frames=args.frames,
        max_n_iters=None,
        on_policy_collected_frames_per_batch=frames_per_batch,
        on_policy_n_envs_per_worker=args.num_envs,
        off_policy_collected_frames_per_batch=frames_per_batch,
        off_policy_n_envs_per_worker=args.num_envs,
        off_policy_n_optimizer_steps=max(1, round(frames_per_batch * OFF_POLICY_STEPS_PER_FRAME)),
        off_policy_memory_size=min(
            config.off_policy_memory_size, max(args.frames, frames_per_batch)
        ),
        evaluation=False,  # ours runs instead (callback below)
        evaluation_interval=frames_per_batch,
        evaluation_episodes=EVAL_EPISODES,  # BenchMARL's test env = our evaluation env
        evaluation_deterministic_actions=True,
        render=False,
        loggers=[],
        create_json=False,
        checkpoint_interval=0,
        checkpoint_at_end=False,
    )
    return replace_fields(config, overrides, "experiment")


def explore_epsilon(experiment: Experiment) -> float:
    """The current epsilon of an epsilon-greedy collection policy, else NaN."""
    policy = experiment.group_policies[GROUP]
    layer = policy[-1] if isinstance(policy, TensorDictSequential) else policy
    eps = getattr(layer, "eps", None)
    return float(eps) if eps is not None else math.nan


class OurProtocol(Callback):
    """Counts episodes and updates, logs train rows, runs our evaluation on schedule."""

    def __init__(self, run: RunFolder, eval_seed: int, t_limit: int, eval_every: int):
        super().__init__()
        self.run, self.eval_seed, self.t_limit = run, eval_seed, t_limit
        self.eval_every = eval_every
        self.next_eval = 0
        self.episodes = 0
        self.updates = 0
        self.wall_time_s = 0.0
        self.eval_rows: list[dict[str, Any]] = []
        self.train_rows: list[dict[str, Any]] = []
        self._iteration_start = time.perf_counter()
        self._collect_time = 0.0

    def __getstate__(self) -> dict[str, Any]:
        # BenchMARL pickles its callbacks into config.pkl (for reloading, unused here).
        return {"eval_seed": self.eval_seed, "t_limit": self.t_limit}

    @property
    def frames(self) -> int:
        return int(self.experiment.total_frames)

    def start_clock(self) -> None:
        self._iteration_start = time.perf_counter()

    def evaluate_now(self) -> None:
        with torch.random.fork_rng(devices=[]):  # leave BenchMARL's random stream alone
            metrics = evaluate(
                self.experiment.policy, self.experiment.test_env, self.eval_seed, self.t_limit
            )
        row = {"frames": self.frames, "episodes": self.episodes, "updates": self.updates}
        row["wall_time_s"] = round(self.wall_time_s, 3)
        self.eval_rows.append({**row, **metrics})
        self.next_eval = self.frames + self.eval_every
        self.run.write_progress(self.eval_rows, self.train_rows)
        print(
            f"[eval] frames {self.frames}: targets found {metrics['targets_found']:.2f}, "
            f"reward {metrics['episode_reward']:.1f}, success {metrics['success_rate']:.2f}",
            flush=True,
        )

    def on_batch_collected(self, batch: TensorDictBase) -> None:
        self._collect_time = time.perf_counter() - self._iteration_start
        self.episodes += int(batch.get(("next", "done")).sum())

    def on_train_end(self, training_td: TensorDictBase, group: str) -> None:
        now = time.perf_counter()
        elapsed = now - self._iteration_start
        self.wall_time_s += elapsed
        steps = training_td.batch_size[0] if training_td.batch_dims else 1
        self.updates += steps
        losses = [
            training_td.get(key).float().mean().item()
            for key in training_td.keys(include_nested=False)
            if isinstance(key, str) and key.startswith("loss")
        ]
        frames_per_batch = self.experiment.config.collected_frames_per_batch(
            self.experiment.on_policy
        )
        self.train_rows.append(
            {
                "frames": self.frames,
                "updates": self.updates,
                "loss": sum(losses) if losses else math.nan,
                "epsilon": explore_epsilon(self.experiment),
                "frames_per_s": frames_per_batch / max(self._collect_time, 1e-9),
                "updates_per_s": steps / max(elapsed - self._collect_time, 1e-9),
            }
        )
        last = self.experiment.n_iters_performed + 1 >= self.experiment.config.get_max_n_iters(
            self.experiment.on_policy
        )
        if self.frames >= self.next_eval or last:
            self.evaluate_now()
        self.start_clock()  # evaluation time is not training time


def build_config(args, overrides: dict[str, dict[str, Any]]) -> tuple[dict[str, Any], tuple]:
    """(config.yaml's content, (algorithm, model, experiment configs)) of one run.

    The dict records everything that was run and is what the fingerprint hashes.
    """
    env = env_config_dict(args.scenario, n_uavs=args.n_uavs, **overrides["env"])
    algo_cls = algorithm_config_registry[args.algorithm]
    algo = replace_fields(algo_cls.get_from_yaml(), overrides["algo"], f"{args.algorithm} config")
    model = replace_fields(MlpConfig.get_from_yaml(), overrides["model"], "mlp model")
    experiment = experiment_config(args, algo.on_policy(), env["t_limit"], overrides["experiment"])
    frames_per_batch = experiment.collected_frames_per_batch(algo.on_policy())
    recorded_experiment = {
        k: v for k, v in dataclasses.asdict(experiment).items() if k not in PRESENTATION_FIELDS
    }
    return {
        "framework": {"name": "benchmarl", "version": versions()["benchmarl"]},
        "env": env,
        "algo": {
            "name": f"{LABEL_PREFIX}{args.algorithm}",
            "benchmarl_algorithm": args.algorithm,
            **plain(dataclasses.asdict(algo)),
        },
        "model": {"name": "mlp", **plain(dataclasses.asdict(model))},
        "experiment": plain(recorded_experiment),
        "budget": {
            "name": args.budget,
            "total_frames": args.frames,
            "frames_per_batch": frames_per_batch,
            "iterations": experiment.get_max_n_iters(algo.on_policy()),
            "num_envs": args.num_envs,
            "eval_every": args.eval_every or frames_per_batch,
            "eval_episodes": EVAL_EPISODES,
        },
        "seed": args.seed,
        "device": args.device,
        "threads": args.threads,
        "out_dir": str(args.out),
        "overwrite": args.overwrite,
    }, (algo, model, experiment)


def run_path(args, items: Sequence[str]) -> Path:
    scenario = f"{args.scenario}{folder_variant(items, 'env')}"
    algo = f"{LABEL_PREFIX}{args.algorithm}{folder_variant(items, 'algo')}"
    return Path(args.out) / scenario / algo / f"n{args.n_uavs}" / f"seed{args.seed}"


def train(args) -> dict[str, Any]:
    """Run (or skip, if finished with the same config) one cell; return its summary."""
    overrides = parse_overrides(args.set)
    config, (algo, model, experiment_cfg) = build_config(args, overrides)
    run = RunFolder(run_path(args, args.set))
    moved = run.claim(config, overwrite=args.overwrite)
    if moved is not None:
        print(f"[overwrite] moved the old run to {moved}")
    finished = run.finished_summary()
    if finished is not None:
        print(f"[skip] {run.path} already finished")
        return finished
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    run.path.mkdir(parents=True, exist_ok=True)
    run.summary.unlink(missing_ok=True)  # an unfinished run of this config starts over
    run.write_config(config)
    t_limit = config["env"]["t_limit"]
    task = make_task(args.scenario, n_uavs=args.n_uavs, **overrides["env"])
    protocol = OurProtocol(
        run, args.seed + EVAL_SEED_OFFSET, t_limit, config["budget"]["eval_every"]
    )
    with tempfile.TemporaryDirectory(prefix="benchmarl-") as scratch:
        experiment_cfg.save_folder = scratch
        experiment = Experiment(
            task=task,
            algorithm_config=algo,
            model_config=model,
            seed=args.seed,
            config=experiment_cfg,
            callbacks=[protocol],
        )
        protocol.evaluate_now()  # frame 0: the untrained policy, like our trainer
        protocol.start_clock()
        experiment.run()
    final, best = summary_metrics(protocol.eval_rows)
    summary = {
        "status": "finished",
        "fingerprint": fingerprint(config),
        "scenario": config["env"]["name"],
        "algo": config["algo"]["name"],
        "n_uavs": args.n_uavs,
        "seed": args.seed,
        "budget": args.budget,
        "frames": protocol.frames,
        "episodes": protocol.episodes,
        "updates": protocol.updates,
        "wall_time_s": round(protocol.wall_time_s, 3),
        "device": args.device,
        "final": final,
        "best": best,
        "versions": versions(),
        "framework": "benchmarl",
    }
    run.write_progress(protocol.eval_rows, protocol.train_rows)
    run.write_summary(summary)
    return summary


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m benchmarl_task.run",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--algorithm", required=True, choices=ALGORITHMS)
    p.add_argument("--scenario", default="search", choices=scenario_names())
    p.add_argument("--n-uavs", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frames", type=int, required=True, help="total frames (env steps) to collect")
    p.add_argument("--out", type=Path, required=True, help="sweep folder (the report's input)")
    p.add_argument("--budget", default="benchmarl", help="budget label recorded in summary.json")
    p.add_argument("--num-envs", type=int, default=10, help="batched envs for collection")
    p.add_argument(
        "--frames-per-batch",
        type=int,
        default=0,
        help="frames per iteration (0: num_envs x t_limit)",
    )
    p.add_argument(
        "--eval-every", type=int, default=0, help="frames between evaluations (0: every iteration)"
    )
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=1, help="torch threads (0: torch's default)")
    p.add_argument("--overwrite", action="store_true", help="move a run of another config aside")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.frames < 1 or args.num_envs < 1 or args.n_uavs < 1:
        parser().error("--frames, --num-envs and --n-uavs must be positive")
    try:
        summary = train(args)
    except ValueError as error:  # ConfigError, RunConfigMismatch, bad --set
        print(f"error: {error}", file=sys.stderr)
        return 2
    final = summary["final"]
    print(
        f"[done] {summary['algo']} {summary['scenario']} n={summary['n_uavs']} "
        f"seed={summary['seed']}: targets found {final['targets_found']:.2f}, reward "
        f"{final['episode_reward']:.1f}, success {final['success_rate']:.2f}, "
        f"{summary['wall_time_s']:.0f}s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
