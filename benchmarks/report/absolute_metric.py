"""The absolute metric of each run: its policy re-evaluated on 10x the evaluation episodes.

Gorsane et al. (2022) recommend, besides the evaluation curve, an "absolute metric":
the best policy found during training, re-evaluated on 10 times the evaluation episodes.
A learner's run folder keeps that policy in `best_policy.pt` (the weights at its best
evaluation, the summary's "best" row); non-learners have one policy, and run folders
written before `best_policy.pt` existed fall back to `checkpoint.pt` (the final policy).
The re-evaluation uses an env seeded apart from both the training stream and the
evaluation stream, so its episodes are not the ones the best evaluation was picked on:
the optimistic pick is re-measured on fresh episodes with a tenth of the noise.

A run measures it itself at its end (`budget.absolute_episodes` greedy episodes, 10x
`eval_episodes` by default; `summary.json` "absolute"), so a report of a committed grid
carries it without the checkpoints: `summary_absolute` reads it, and `measure_all` only
re-evaluates the runs whose summary predates it. Re-evaluation loads torch, builds the env and the policy from the run's `config.yaml`
and `best_policy.pt` (else `checkpoint.pt`) and runs `EPISODES_FACTOR * budget.eval_episodes` greedy episodes
(`algos.training.evaluation.evaluate`). Results are cached in `<out>/absolute_metric.json`, keyed
by run folder and the checkpoint's SHA-256, so re-running a report costs nothing.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from algos.training.run_folder import METRICS, atomic_write_text, load_torch_file
from benchmarks.report.sweep_runs import CorruptRunError, FinishedRun, RunKey

EPISODES_FACTOR = 10
# seed + this: neither training (seed) nor evaluation (seed + EVAL_SEED_OFFSET)
SEED_OFFSET = 2_000_029
CACHE_FILE = "absolute_metric.json"


def load_config(run_dir: Path) -> Any:
    """The run's typed `TrainConfig`, rebuilt from its resolved `config.yaml`."""
    from omegaconf import OmegaConf

    from algos.registry import get_algorithm
    from conf.schema import BudgetConfig, EnvConfig, LoggerConfig, TrainConfig

    raw = OmegaConf.to_container(OmegaConf.load(run_dir / "config.yaml"))
    algo_cls = get_algorithm(raw["algo"]["name"])
    schemas = {
        "env": EnvConfig,
        "algo": algo_cls.config_class(name=algo_cls.name),
        "budget": BudgetConfig,
        "logger": LoggerConfig,
    }
    sections = {
        key: OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), raw[key]))
        for key, schema in schemas.items()
    }
    return TrainConfig(**sections, **{k: v for k, v in raw.items() if k not in schemas})


def measure(
    run_dir: Path, episodes_factor: int = EPISODES_FACTOR, seed_offset: int = SEED_OFFSET
) -> dict[str, float]:
    """The best policy of a finished run on `episodes_factor` x its evaluation episodes.

    With factor 1 and the trainer's `EVAL_SEED_OFFSET` it repeats the run's best
    evaluation exactly (tested): the policy is the one that was evaluated."""
    import torch

    from algos.registry import get_algorithm
    from algos.training import components
    from algos.training.evaluation import evaluate

    cfg = load_config(run_dir)
    # Safely (weights_only): a shared run folder's file runs nothing (`load_torch_file`).
    checkpoint = load_torch_file(
        policy_file(run_dir), "delete the run folder from the report's input, or re-train it"
    )
    device = torch.device("cpu")
    torch.manual_seed(cfg.seed)  # network initialisation: overwritten by the checkpoint
    seed = cfg.seed + seed_offset
    env = components.make_env(cfg, episodes_factor * cfg.budget.eval_episodes, seed, device)
    algo = get_algorithm(cfg.algo.name)(cfg.algo, env)
    actor, _, _ = components.make_policy(algo, device)
    if algo.learns:
        # The trainer checkpoints the loss module, whose parameters are the actor's.
        loss_module, _, _ = components.make_learner(cfg, algo, actor, device)
        loss_module.load_state_dict(checkpoint["loss"])
    metrics = evaluate(
        actor, components.with_transforms(env, algo, cfg.compile_env), seed, cfg.env.t_limit
    )
    return {m: float(metrics[m]) for m in METRICS}


def policy_file(run_dir: Path) -> Path:
    """best_policy.pt where the trainer wrote one, else checkpoint.pt."""
    best = run_dir / "best_policy.pt"
    return best if best.is_file() else run_dir / "checkpoint.pt"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def summary_absolute(run: FinishedRun) -> dict[str, float] | None:
    """The absolute metric the run measured at its end, or None if its summary has none."""
    recorded = run.summary.get("absolute")
    if not isinstance(recorded, dict) or "targets_found" not in recorded:
        return None
    return {m: float(recorded.get(m, float("nan"))) for m in METRICS}


def recorded_all(runs: Sequence[FinishedRun]) -> dict[RunKey, dict[str, float]]:
    """Every run's own end-of-run absolute metric, where its summary has one."""
    return {run.key: found for run in runs if (found := summary_absolute(run)) is not None}


def measure_all(runs: Sequence[FinishedRun], out_dir: Path) -> dict[RunKey, dict[str, float]]:
    """Every run's absolute metric, from the cache where its checkpoint is unchanged."""
    cache_path = Path(out_dir) / CACHE_FILE
    cache: dict[str, Any] = {}
    if cache_path.is_file():
        try:
            cache = json.loads(cache_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            cache = {}  # a damaged cache is only a cache: measure again
    measured: dict[RunKey, dict[str, float]] = {}
    for run in runs:
        if (recorded := summary_absolute(run)) is not None:
            measured[run.key] = recorded
            continue
        checkpoint = policy_file(run.path)
        if not checkpoint.is_file():
            raise CorruptRunError(
                run.path, "summary.json says finished but checkpoint.pt is missing"
            )
        digest = _sha256(checkpoint)
        entry = cache.get(run.key.name)
        if not (isinstance(entry, dict) and entry.get("checkpoint_sha256") == digest):
            try:
                metrics = measure(run.path)
            except Exception as error:  # an unreadable checkpoint or config names its folder
                raise CorruptRunError(
                    run.path, f"cannot re-evaluate its checkpoint ({error})"
                ) from error
            entry = {"checkpoint_sha256": digest, "episodes_factor": EPISODES_FACTOR, **metrics}
            cache[run.key.name] = entry
            atomic_write_text(cache_path, json.dumps(cache, indent=1, sort_keys=True) + "\n")
        measured[run.key] = {m: float(entry[m]) for m in METRICS}
    return measured
