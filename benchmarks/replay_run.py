"""Rebuild a run's policy from its folder, and play its greedy evaluation episodes.

`benchmarks.replay` draws what `play` returns. Everything the trainer uses to build a run
is reused as is (`make_env`, `with_transforms`, `make_policy`, the algorithm's own
`make_loss` for the checkpoint's state_dict, `greedy_rollout`), so a replayed episode is
the evaluation's episode, not a look-alike. Every way a folder can fail to describe one
policy raises `ReplayError` naming the file and what is missing or inconsistent.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

import conf
from algos.base import Algorithm
from algos.random_policy import Random
from algos.registry import ALGORITHMS, LEARNERS, get_algorithm
from algos.training.components import EVAL_SEED_OFFSET, make_env, make_policy, with_transforms
from algos.training.evaluation import (
    episode_observations,
    episode_states,
    episode_stats,
    greedy_rollout,
)
from algos.training.run_folder import CorruptRunFolder, RunFolder
from conf.run_identity import fingerprint
from conf.schema import BudgetConfig, LoggerConfig, TrainConfig, register_configs
from envs.animation import EpisodeTrace, trace_from_states
from envs.config import EnvConfig

CONF_DIR = Path(conf.__file__).resolve().parent
RUN_LAYOUT = "<out_dir>/<budget>/<scenario>/<algo>/n<n>/seed<s>/"
NON_LEARNERS = tuple(name for name in ALGORITHMS if name not in LEARNERS)
MAX_LISTED = 6


class ReplayError(ValueError):
    """Input a replay cannot use; the message names the file and what is wrong."""


def scenarios() -> list[str]:
    """The env presets `env=<name>` (conf/env/*.yaml)."""
    return sorted(path.stem for path in (CONF_DIR / "env").glob("*.yaml"))


def typed_config(raw, source: str) -> TrainConfig:
    """A recorded config (plain YAML) back into the typed `TrainConfig`.

    The schema is the one Hydra composes against, with the algorithm's own config class
    (from the registry) as the `algo` node: an unknown key, a wrong type or a value the
    configs' rules reject fails here, naming the key. Fields added to the code since
    the run take their defaults.
    """
    name = OmegaConf.select(raw, "algo.name") if OmegaConf.is_config(raw) else None
    if name is None:
        raise ReplayError(f"{source} has no algo.name, so it does not describe a run")
    if name not in ALGORITHMS:
        raise ReplayError(
            f"{source} names algo {name!r}, which is not in the registry "
            f"(algos/registry.py); known: {', '.join(ALGORITHMS)}"
        )
    algo_config = get_algorithm(name).config_class(name=name)
    schema = OmegaConf.structured(
        TrainConfig(env=EnvConfig(), algo=algo_config, budget=BudgetConfig(), logger=LoggerConfig())
    )
    try:
        cfg = OmegaConf.to_object(OmegaConf.merge(schema, raw))
        cfg.validate()
    except (OmegaConfBaseException, ValueError) as error:
        raise ReplayError(f"{source} is not a valid config: {error}") from None
    return cfg


def resolve_replay_device(requested: str | None, cfg: TrainConfig) -> torch.device:
    """The requested device, else the run's own when it exists here, else cpu."""
    name = requested or cfg.device
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        if requested:
            raise ReplayError(f"--device {requested} was asked for, but CUDA is not available")
        device = torch.device("cpu")
    if device.type not in ("cpu", "cuda"):
        raise ReplayError(f"device must be cpu, cuda or cuda:N, got {name!r}")
    return device


@dataclass
class ReplayPolicy:
    """A policy ready to play: its typed config, algorithm, greedy actor and device."""

    cfg: TrainConfig
    algo: Algorithm
    actor: Any
    device: torch.device
    source: str
    """Where the weights came from (e.g. "<run>/checkpoint.pt at frame 1600")."""
    frames: int | None = None
    """Training frames behind the weights (None: a non-learner, whose policy is fixed)."""

    @property
    def label(self) -> str:
        cfg = self.cfg
        return f"{self.algo.display_name}, {cfg.env.name}, n={cfg.env.n_uavs}, seed {cfg.seed}"

    @classmethod
    def build(
        cls, cfg: TrainConfig, source: str, device: str | None = None, weights=None, frames=None
    ):
        """Actor built as the trainer builds it; a learner's `weights` are the checkpoint's
        "loss" state_dict (the online network lives under the loss module's actor)."""
        device = resolve_replay_device(device, cfg)
        # The algorithm reads only specs and the env config from this env; construction
        # draws nothing from the episode stream.
        algo = get_algorithm(cfg.algo.name)(cfg.algo, make_env(cfg, 1, cfg.seed, device))
        actor, _, _ = make_policy(algo, device)
        if algo.learns:
            if weights is None:
                raise ReplayError(f"{cfg.algo.name} learns: replaying it needs its weights")
            load_weights(algo, actor, weights, source, device)
        actor.eval()
        return cls(cfg, algo, actor, device, source, frames if algo.learns else None)


def load_weights(algo: Algorithm, actor, saved: dict, source: str, device) -> None:
    """Load the loss module's state_dict into `actor`, or say which shapes disagree."""
    loss = algo.make_loss(actor).to(device)
    expected = loss.state_dict()
    problems = [
        f"{key}: checkpoint {list(saved[key].shape)}, this config {list(value.shape)}"
        for key, value in expected.items()
        if key in saved and tuple(saved[key].shape) != tuple(value.shape)
    ]
    problems += [f"{key}: missing from the checkpoint" for key in expected if key not in saved]
    problems += [f"{key}: not in this config's network" for key in saved if key not in expected]
    if problems:
        cfg = algo.config
        listed = "\n".join(f"  {line}" for line in problems[:MAX_LISTED])
        more = (
            f"\n  ... and {len(problems) - MAX_LISTED} more" if len(problems) > MAX_LISTED else ""
        )
        raise ReplayError(
            f"{source} does not fit its config.yaml (algo={cfg.name}, "
            f"env.n_uavs={algo.n_agents}, observation size {algo.obs_dim}); "
            f"{len(problems)} parameter(s) differ:\n{listed}{more}\n"
            "The checkpoint was written by a run of another config."
        )
    loss.load_state_dict(saved)


def load_run(run_dir: str | Path, device: str | None = None) -> ReplayPolicy:
    """The policy of a run folder, after checking that its files agree with each other."""
    run = RunFolder(run_dir)
    if not run.path.is_dir():
        raise ReplayError(f"no run folder at {run.path}")
    if not run.config.is_file():
        nested = next(run.path.glob("**/config.yaml"), None)
        hint = f"; it holds runs, e.g. {nested.parent}" if nested is not None else ""
        raise ReplayError(
            f"{run.path} has no config.yaml, so it is not a run folder ({RUN_LAYOUT}, "
            f"written by python -m benchmarks.train){hint}"
        )
    try:
        raw = OmegaConf.load(run.config)
    except Exception as error:  # a YAML syntax error of any kind
        raise ReplayError(f"{run.config} cannot be read: {error}") from None
    cfg = typed_config(raw, str(run.config))
    check_summary(run, OmegaConf.to_container(raw), cfg)
    if not get_algorithm(cfg.algo.name).learns:
        return ReplayPolicy.build(cfg, "no checkpoint needed (non-learner)", device)
    if not run.checkpoint.is_file():
        raise ReplayError(
            f"{run.path} has no checkpoint.pt: {cfg.algo.name} learns, so its trained "
            "weights are needed (the run has not reached its first evaluation, or the file "
            "was removed); train or resume it with python -m benchmarks.train"
        )
    try:
        checkpoint = run.load_checkpoint()
    except CorruptRunFolder as error:  # already one line naming the file (nothing ran)
        raise ReplayError(str(error)) from None
    except Exception as error:  # truncated or foreign file: torch raises many kinds
        raise ReplayError(f"{run.checkpoint} cannot be loaded: {error}") from None
    weights = checkpoint.get("loss") if isinstance(checkpoint, dict) else None
    if not isinstance(weights, dict):
        raise ReplayError(
            f"{run.checkpoint} holds no network weights (no 'loss' state_dict), but "
            f"{cfg.algo.name} learns: the checkpoint is not this run's"
        )
    frames = checkpoint.get("counters", {}).get("frames")
    source = f"{run.checkpoint} at frame {frames}"
    return ReplayPolicy.build(cfg, source, device, weights, frames)


def check_summary(run: RunFolder, recorded: dict, cfg: TrainConfig) -> None:
    """A finished run's summary.json must describe the config in its config.yaml."""
    if not run.summary.is_file():
        return  # an unfinished run: its checkpoint is still a policy to watch
    try:
        summary = json.loads(run.summary.read_text())
    except ValueError as error:
        raise ReplayError(f"{run.summary} is not valid JSON: {error}") from None
    expected = fingerprint(recorded)
    found = summary.get("fingerprint")
    if found is not None and found != expected:
        raise ReplayError(
            f"{run.summary} has config fingerprint {found}, but {run.config} gives "
            f"{expected}: the config was edited after the run, or the folder mixes the "
            "files of two runs"
        )
    if summary.get("seed", cfg.seed) != cfg.seed:
        raise ReplayError(
            f"{run.summary} is of seed {summary['seed']}, {run.config} of seed {cfg.seed}"
        )


def compose_scenario(
    algo: str, scenario: str, n_uavs: int | None = None, overrides=()
) -> TrainConfig:
    """The typed config `benchmarks.train algo=<algo> env=<scenario> ...` would run."""
    if algo not in ALGORITHMS:
        raise ReplayError(f"unknown algo {algo!r}; the registry has {', '.join(ALGORITHMS)}")
    if algo in LEARNERS:
        raise ReplayError(
            f"{algo} learns, so it needs trained weights: pass its run folder instead "
            f"({RUN_LAYOUT}); --algo takes a non-learner: {', '.join(NON_LEARNERS)}"
        )
    if scenario not in scenarios():
        raise ReplayError(
            f"unknown scenario {scenario!r}; the env presets (conf/env/) are "
            f"{', '.join(scenarios())}"
        )
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException

    register_configs(ALGORITHMS)
    chosen = [f"algo={algo}", f"env={scenario}", "progress=false", *overrides]
    if n_uavs is not None:
        chosen.append(f"env.n_uavs={n_uavs}")
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            composed = compose("config", overrides=chosen)
        cfg = OmegaConf.to_object(composed)
        cfg.validate()
    except (HydraException, OmegaConfBaseException, ValueError) as error:
        raise ReplayError(f"cannot compose {' '.join(chosen)}: {error}") from None
    return cfg


@dataclass
class ReplayResult:
    """A replayed batch: statistics of every episode, traces of the drawn ones."""

    label: str
    source: str
    """Where the policy came from (`ReplayPolicy.source`)."""
    seed: int
    """Env seed of the batch."""
    batch: int
    is_evaluation: bool
    """The batch is the run's evaluation batch (same size, seed and device type)."""
    stochastic_actions: bool
    """The policy draws its actions at random (random): not the evaluation's actions."""
    n_targets: int
    traces: list[EpisodeTrace]
    targets_found: list[int]
    episode_length: list[int]
    episode_reward: list[float]
    gifs: list[Path] = field(default_factory=list)
    policy_frames: int | None = None
    """Training frames behind the replayed weights (None for a non-learner)."""
    recorded: tuple[int, float] | None = None
    """(frames, targets_found) of the run's final evaluation (eval.csv), if any."""


def play(policy: ReplayPolicy, episodes: int, seed: int | None = None) -> ReplayResult:
    """Play the evaluation batch greedily; trace its first `episodes` rows."""
    cfg, device = policy.cfg, policy.device
    eval_seed = cfg.seed + EVAL_SEED_OFFSET
    env_seed = eval_seed if seed is None else seed
    # Batch rows draw from one generator, so row k depends on the batch size: keep the
    # evaluation's unless more episodes are asked for.
    batch = max(cfg.budget.eval_episodes, episodes)
    env = with_transforms(make_env(cfg, batch, env_seed, device), policy.algo, cfg.compile_env)
    torch.manual_seed(env_seed)  # the random policy's actions: reproducible replays
    rollout = greedy_rollout(policy.actor, env, env_seed, cfg.env.t_limit)
    stats = episode_stats(rollout).cpu()
    traces = [
        trace_from_states(episode_states(rollout, k), cfg.env, episode_observations(rollout, k))
        for k in range(episodes)
    ]
    return ReplayResult(
        label=policy.label,
        source=policy.source,
        seed=env_seed,
        batch=batch,
        is_evaluation=env_seed == eval_seed
        and batch == cfg.budget.eval_episodes
        and device.type == torch.device(cfg.device).type,
        stochastic_actions=isinstance(policy.algo, Random),
        n_targets=getattr(env, "base_env", env).n_targets,
        traces=traces,
        targets_found=stats.get("targets_found").reshape(-1).tolist(),
        episode_length=stats.get("episode_length").reshape(-1).tolist(),
        episode_reward=stats.get("episode_reward").reshape(-1).tolist(),
        policy_frames=policy.frames,
    )
