"""The one training loop shared by every algorithm.

collect B whole episodes -> store them -> gradient updates -> target update ->
epsilon schedule -> periodic greedy evaluation -> checkpoint.

Every batch starts from fresh episodes (the collector resets at each iteration), so
the state between two batches is just networks, optimizer, replay buffer and random
generators: a checkpoint there resumes bit-exactly.
"""

from __future__ import annotations

import math
import time
from typing import Any

import torch
from omegaconf import OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import (
    LazyTensorStorage,
    RandomSampler,
    ReplayBuffer,
    SliceSampler,
    TensorDictReplayBuffer,
)
from torchrl.envs import Compose, EnvBase, TransformedEnv
from tqdm.auto import tqdm

from algos.base import Algorithm, LearnerConfig
from algos.evaluation import evaluate, evaluation_video
from algos.preemption import PreemptionGuard
from algos.registry import get_algorithm
from algos.run_folder import (
    EVAL_COLUMNS,
    METRICS,
    TRAIN_COLUMNS,
    RunFolder,
    atomic_write_text,
    versions,
    write_csv,
)
from algos.training_log import make_logger
from conf.run_identity import fingerprint
from conf.schema import TrainConfig
from envs import UAVSearchEnv

EVAL_SEED_OFFSET = 1_000_003  # eval env seed = seed + offset: never the training stream


class DivergenceError(RuntimeError):
    """A gradient update produced a non-finite loss or gradient; the run stops."""


def resolve_device(name: str) -> torch.device:
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device={name!r} was asked for but CUDA is not available; use device=cpu")
    if device.type not in ("cpu", "cuda"):
        raise ValueError(f"device must be cpu, cuda or cuda:N, got {name!r}")
    return device


def make_env(cfg, num_envs: int, seed: int, device) -> UAVSearchEnv:
    return UAVSearchEnv(num_envs=num_envs, device=device, seed=seed, config=cfg.env)


def with_transforms(env: UAVSearchEnv, algo: Algorithm) -> EnvBase:
    transforms = algo.env_transforms()
    return TransformedEnv(env, Compose(*transforms)) if transforms else env


def first_episodes(batch: TensorDictBase) -> TensorDictBase:
    """Keep each env row's first episode, flattened env-major into whole trajectories.

    Rows that finished early were auto-reset and started a second episode that the
    batch cut off; it is dropped, so the buffer only ever holds whole episodes.
    """
    traj_ids = batch.get(("collector", "traj_ids"))
    return batch[traj_ids == traj_ids[:, :1]]


def replay_episodes(batch: TensorDictBase, algo: Algorithm) -> TensorDictBase:
    """A collected batch as the replay buffer stores it: whole episodes, only needed keys."""
    return first_episodes(batch).select(*algo.replay_keys(), strict=False)


def make_policy(algo: Algorithm, device) -> tuple[Any, Any, Any]:
    """(greedy actor, epsilon-greedy module or None, the policy the collector runs)."""
    actor = algo.make_actor().to(device)
    exploration = algo.make_exploration().to(device) if algo.learns else None
    policy = TensorDictSequential(actor, exploration) if algo.learns else actor
    return actor, exploration, policy


def make_replay_buffer(cfg, algo: Algorithm, device) -> TensorDictReplayBuffer:
    """Capacity and batch counted in episodes (SPEC §3)."""
    t_limit = cfg.env.t_limit
    capacity = cfg.algo.buffer_episodes * t_limit
    if algo.recurrent:
        sampler = SliceSampler(
            slice_len=t_limit,
            traj_key=("collector", "traj_ids"),
            strict_length=False,  # successful episodes are shorter than t_limit
            output_layout="batch_time",  # [32, t_limit] with ("collector", "mask")
            # Episode bounds computed once per extend (which clears the cache), not at
            # every sample: the same slices, ~0.25 ms less per update.
            cache_values=True,
        )
    else:
        sampler = RandomSampler()
    # TensorDictReplayBuffer, not ReplayBuffer: only it writes the sampler's info (the
    # padding mask of short episodes) into the sampled batch.
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(capacity, device=device),
        sampler=sampler,
        batch_size=cfg.algo.batch_episodes * t_limit,
    )


def make_collector(env: EnvBase, policy, frames_per_batch: int, n_batches: int, device):
    """A collector whose every batch is fresh, whole episodes (it resets each iteration)."""
    return Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=max(n_batches, 1) * frames_per_batch,
        reset_at_each_iter=True,
        device=device,
        auto_register_policy_transforms=False,  # with_transforms() already added them
    )


def make_learner(cfg, algo: Algorithm, actor, device) -> tuple[Any, Any, Any]:
    """(loss module, target-network updater, optimizer); all None for a non-learner."""
    if not algo.learns:
        return None, None, None
    loss_module = algo.make_loss(actor).to(device)
    target_updater = algo.make_target_updater(loss_module)
    optimizer = torch.optim.Adam(loss_module.parameters(), lr=cfg.algo.lr)
    return loss_module, target_updater, optimizer


def buffer_snapshot(buffer: ReplayBuffer | None) -> dict[str, Any] | None:
    """The filled part of the buffer and its write cursor (state_dict() would save the
    whole preallocated storage: hundreds of MB for a mostly empty buffer)."""
    if buffer is None or len(buffer) == 0:
        return None
    return {"data": buffer.storage[: len(buffer)].clone(), "writer": buffer.writer.state_dict()}


def buffer_restore(buffer: ReplayBuffer | None, snapshot: dict[str, Any] | None) -> None:
    if buffer is not None and snapshot is not None:
        buffer.extend(snapshot["data"])
        buffer.writer.load_state_dict(snapshot["writer"])


def epsilon_at(frames: int, cfg) -> float:
    if not isinstance(cfg.algo, LearnerConfig):  # non-learning entries do not explore
        return math.nan
    fraction = min(frames / max(cfg.budget.eps_anneal_frames, 1), 1.0)
    return cfg.algo.eps_init + fraction * (cfg.algo.eps_min - cfg.algo.eps_init)


def train(cfg: TrainConfig, run_path) -> dict[str, Any]:
    """Run (or resume, or skip) one benchmark cell; return its summary.

    `cfg` is the typed config object (`OmegaConf.to_object` of the Hydra config).
    SIGUSR2 / SIGTERM make it checkpoint at the next batch boundary and raise
    `algos.preemption.Preempted`; the previous signal handlers are back afterwards.
    """
    with PreemptionGuard() as guard:
        return _train(cfg, run_path, guard)


def _train(cfg: TrainConfig, run_path, guard: PreemptionGuard) -> dict[str, Any]:
    cfg.validate()
    device = resolve_device(cfg.device)
    run = RunFolder(run_path)
    config = OmegaConf.to_container(OmegaConf.structured(cfg))
    moved = run.claim(config, overwrite=cfg.overwrite)
    if moved is not None:
        print(f"[overwrite] moved the old run to {moved}")
    finished = run.finished_summary()
    if finished is not None:
        print(f"[skip] {run.path} already finished")
        return finished
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    run.path.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run.config, OmegaConf.to_yaml(config))
    budget, t_limit = cfg.budget, cfg.env.t_limit
    torch.manual_seed(cfg.seed)

    # -- components ------------------------------------------------------------------
    algo_cls = get_algorithm(cfg.algo.name)
    base_env = make_env(cfg, budget.num_envs, cfg.seed, device)
    algo = algo_cls(cfg.algo, base_env)
    env = with_transforms(base_env, algo)
    eval_seed = cfg.seed + EVAL_SEED_OFFSET
    eval_env = with_transforms(make_env(cfg, budget.eval_episodes, eval_seed, device), algo)
    actor, exploration, policy = make_policy(algo, device)

    # -- collector: every batch is num_envs fresh, whole episodes --------------------
    frames_per_batch = budget.num_envs * t_limit
    n_batches = math.ceil(budget.total_frames / frames_per_batch)

    # -- replay buffer: capacity and batch counted in episodes (SPEC §3) --------------
    buffer = make_replay_buffer(cfg, algo, device) if algo.learns else None

    # -- loss, target network, optimizer ---------------------------------------------
    loss_module, target_updater, optimizer = make_learner(cfg, algo, actor, device)

    # -- logger ------------------------------------------------------------------------
    logger = make_logger(cfg, run.path)

    # -- resume ------------------------------------------------------------------------
    state = {
        "batches": 0,
        "frames": 0,
        "episodes": 0,
        "updates": 0,
        "wall_time_s": 0.0,
        "update_credit": 0.0,
        "eval_rows": [],
        "train_rows": [],
        "next_eval": 0,
    }
    checkpoint = run.load_checkpoint()
    if checkpoint is not None:
        state = checkpoint["counters"]
        if algo.learns:
            loss_module.load_state_dict(checkpoint["loss"])
            optimizer.load_state_dict(checkpoint["optimizer"])
            target_updater.counter = checkpoint.get("target_counter", 0)
        buffer_restore(buffer, checkpoint["buffer"])
        print(f"[resume] {run.path} from frame {state['frames']}")

    def save_checkpoint() -> None:
        run.save_checkpoint(
            {
                "counters": state,
                "loss": loss_module.state_dict() if algo.learns else None,
                "optimizer": optimizer.state_dict() if algo.learns else None,
                "target_counter": getattr(target_updater, "counter", 0),
                "buffer": buffer_snapshot(buffer),
                "rng": {"torch": torch.get_rng_state(), "env": base_env._generator.get_state()},
            }
        )
        write_csv(run.eval_csv, EVAL_COLUMNS, state["eval_rows"])
        write_csv(run.train_csv, TRAIN_COLUMNS, state["train_rows"])

    def run_evaluation() -> None:
        metrics = evaluate(actor, eval_env, eval_seed, t_limit)
        row = {k: state[k] for k in ("frames", "episodes", "updates")}
        row["wall_time_s"] = round(state["wall_time_s"], 3)
        state["eval_rows"].append({**row, **metrics})
        state["next_eval"] = state["frames"] + budget.eval_every
        logger.log(metrics, step=state["frames"], prefix="eval")
        # The best policy so far (the summary's "best" row, first of equals), for the
        # absolute metric of Gorsane et al.: re-evaluated later on 10x the episodes.
        best_key = [metrics["targets_found"], metrics["episode_reward"]]
        if algo.learns and (state.get("best_key") is None or best_key > state["best_key"]):
            state["best_key"] = best_key
            run.save_best_policy({"frames": state["frames"], "loss": loss_module.state_dict()})

    remaining = n_batches - state["batches"]
    collector = make_collector(env, policy, frames_per_batch, remaining, device)
    # Restore the generators after building everything: construction may draw from them.
    if checkpoint is not None:
        torch.set_rng_state(checkpoint["rng"]["torch"])
        base_env._generator.set_state(checkpoint["rng"]["env"])

    # -- loop --------------------------------------------------------------------------
    if not state["eval_rows"]:
        run_evaluation()
    bar = tqdm(
        total=n_batches * frames_per_batch,
        initial=state["frames"],
        unit="frame",
        disable=not cfg.progress,
        desc=f"{cfg.algo.name} n={cfg.env.n_uavs} s={cfg.seed}",
    )
    checkpoint_every = budget.checkpoint_every or budget.eval_every
    next_checkpoint = state["frames"] + checkpoint_every
    batches = iter(collector) if remaining > 0 else iter(())
    for _ in range(remaining):
        start = time.perf_counter()
        epsilon = epsilon_at(state["frames"], cfg)
        if exploration is not None:
            exploration.eps.fill_(epsilon)
        episodes = replay_episodes(next(batches), algo)
        collect_time = time.perf_counter() - start
        state["batches"] += 1
        state["frames"] += frames_per_batch
        state["episodes"] += budget.num_envs
        losses = []
        if algo.learns:
            buffer.extend(episodes)
            if state["frames"] >= budget.learning_starts:
                state["update_credit"] += budget.num_envs * cfg.algo.updates_per_episode
                while state["update_credit"] >= 1.0:
                    state["update_credit"] -= 1.0
                    try:
                        losses.append(update(algo, buffer, loss_module, optimizer, cfg))
                    except DivergenceError as error:
                        stop_diverged(run, cfg, state, device, fingerprint(config), error)
                    target_updater.step()
                    state["updates"] += 1
        elapsed = time.perf_counter() - start
        state["wall_time_s"] += elapsed
        row = {
            "frames": state["frames"],
            "updates": state["updates"],
            "loss": sum(losses) / len(losses) if losses else float("nan"),
            "epsilon": epsilon,
            "frames_per_s": frames_per_batch / max(collect_time, 1e-9),
            "updates_per_s": len(losses) / max(elapsed - collect_time, 1e-9),
        }
        state["train_rows"].append(row)
        logger.log(
            {k: v for k, v in row.items() if k != "frames"}, step=state["frames"], prefix="train"
        )
        if state["frames"] >= state["next_eval"] or state["batches"] == n_batches:
            run_evaluation()
            bar.set_postfix(
                eps=f"{epsilon:.2f}", found=f"{state['eval_rows'][-1]['targets_found']:.1f}"
            )
        if state["frames"] >= next_checkpoint or state["batches"] == n_batches or guard.requested:
            save_checkpoint()
            next_checkpoint = state["frames"] + checkpoint_every
        if guard.requested:  # even after the last batch: the rerun writes the summary
            bar.close()
            collector.shutdown()
            guard.stop(f"checkpoint at frame {state['frames']} in {run.path}; rerun to resume")
        bar.update(frames_per_batch)
    bar.close()
    collector.shutdown()
    if checkpoint is None and remaining <= 0:
        save_checkpoint()
    if logger.wants_video:  # the final policy's first evaluation episode, as replay draws it
        label = f"{cfg.algo.name}, {cfg.env.name}, n={cfg.env.n_uavs}, seed {cfg.seed}"
        frames = evaluation_video(actor, eval_env, eval_seed, t_limit, label)
        logger.log_video(frames, step=state["frames"])
    summary = make_summary(cfg, state, device, fingerprint(config))
    run.write_summary(summary)
    logger.finish()
    return summary


def sample_batch(algo: Algorithm, buffer, cfg) -> TensorDictBase:
    """One batch of 32 episodes' worth of data, as the loss reads it (timed on its own
    by benchmarks.train_throughput)."""
    batch = buffer.sample()
    if algo.recurrent and batch.ndim == 1:  # full slices come back flat: [32 * T]
        batch = batch.reshape(cfg.algo.batch_episodes, -1)
    return algo.prepare_batch(batch)


def update(algo: Algorithm, buffer, loss_module, optimizer, cfg) -> float:
    """One gradient step on a batch of 32 episodes' worth of data."""
    batch = sample_batch(algo, buffer, cfg)
    loss = loss_module(batch)["loss"]
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    norm = torch.nn.utils.clip_grad_norm_(loss_module.parameters(), cfg.algo.grad_clip)
    # Checked before the step, so the parameters (and checkpoints) stay finite; a
    # non-finite Q at a real step makes the loss non-finite too. One host transfer for
    # both values: on a GPU each .item() / bool() waits for the device.
    loss_value, norm_value = torch.stack([loss.detach(), norm.to(loss.dtype)]).tolist()
    if not (math.isfinite(loss_value) and math.isfinite(norm_value)):
        raise DivergenceError(f"non-finite loss {loss_value} / gradient norm {norm_value}")
    optimizer.step()
    return loss_value


def stop_diverged(
    run: RunFolder, cfg, state: dict[str, Any], device, cell_fingerprint: str, error: Exception
) -> None:
    """Mark the run failed (summary.json status "failed", with the reason) and stop it.

    The summary keeps every key a finished one has (metrics of the last evaluation), so
    sweep tools can read it; the last checkpoint stays as it was, before the divergence.
    """
    reason = f"{error} at update {state['updates'] + 1} (frame {state['frames']})"
    write_csv(run.eval_csv, EVAL_COLUMNS, state["eval_rows"])
    write_csv(run.train_csv, TRAIN_COLUMNS, state["train_rows"])
    run.write_summary(
        {**make_summary(cfg, state, device, cell_fingerprint), "status": "failed", "reason": reason}
    )
    raise DivergenceError(f"run {run.path} diverged: {reason}") from error


def make_summary(cfg, state: dict[str, Any], device, cell_fingerprint: str) -> dict[str, Any]:
    rows = state["eval_rows"]
    final = {k: rows[-1][k] for k in METRICS}
    best_row = max(rows, key=lambda r: (r["targets_found"], r["episode_reward"]))
    return {
        "status": "finished",
        "fingerprint": cell_fingerprint,
        "scenario": cfg.env.name,
        "algo": cfg.algo.name,
        "n_uavs": cfg.env.n_uavs,
        "seed": cfg.seed,
        "budget": cfg.budget.name,
        "frames": state["frames"],
        "episodes": state["episodes"],
        "updates": state["updates"],
        "wall_time_s": round(state["wall_time_s"], 3),
        "device": str(device),
        "final": final,
        "best": {k: best_row[k] for k in METRICS},
        "versions": versions(),
    }
