"""One benchmark cell's run (algorithm, scenario, UAV count, seed): its run folder,
components, counters, evaluations and checkpoints, on its own random stream.

`algos.training.trainer` drives cells, one or several side by side.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Iterator, Sequence
from typing import Any

import torch
from omegaconf import OmegaConf
from tqdm.auto import tqdm

from algos.losses import Batch
from algos.registry import get_algorithm
from algos.training.components import (
    ABSOLUTE_SEED_OFFSET,
    EVAL_SEED_OFFSET,
    DivergenceError,
    buffer_restore,
    buffer_snapshot,
    collection_envs,
    epsilon_at,
    make_collector,
    make_env,
    make_learner,
    make_policy,
    make_replay_buffer,
    replay_episodes,
    resolve_device,
    sample_tensors,
    with_transforms,
)
from algos.training.counters import Counters
from algos.training.evaluation import evaluate, evaluation_video
from algos.training.preemption import PreemptionGuard
from algos.training.run_folder import (
    EVAL_COLUMNS,
    TRAIN_COLUMNS,
    RunFolder,
    atomic_write_text,
    write_csv,
)
from algos.training.run_summary import make_summary
from algos.training.training_log import make_logger
from conf.resources import check_memory
from conf.run_identity import INPUTS_KEY, fingerprint, run_record
from conf.schema import TrainConfig
from envs.realism_hooks import check_input_files


class Cell:
    """One benchmark cell's run: its run folder, components, counters and evaluations.

    Everything a cell does after `start` draws from its own torch RNG stream (`rng`), so
    cells trained side by side draw exactly what each would draw alone. Its counters are
    `state` (`Counters`); the trainer adds each update it makes to `state.updates`.
    """

    def __init__(self, cfg: TrainConfig, run_path, memory_copies: int = 1):
        cfg.validate()
        check_input_files(cfg.env)  # before the folder: it would record a bad file's hash
        check_memory(cfg, copies=memory_copies)  # before anything is allocated
        self.cfg = cfg
        self.device = resolve_device(cfg.device)
        self.run = RunFolder(run_path)
        self.config = run_record(cfg)
        self.fingerprint = fingerprint(self.config)
        self.run.lock()  # released by release(); by the kernel if this process dies
        try:
            moved = self.run.claim(self.config, overwrite=cfg.overwrite)
            if moved is not None:
                print(f"[overwrite] moved the old run to {moved}")
                self.run.unlock()  # the lock moved aside with the old folder
                self.run.lock()
            self.finished, problem = self.run.summary_status()
        except BaseException:
            self.run.unlock()
            raise
        if self.finished is not None:
            print(f"[skip] {self.run.path} already finished")
            self.run.unlock()
        elif problem is not None:
            print(f"[incomplete] {self.run.path}: {problem}; the run is resumed (or re-trained)")
        self._rng_state: dict[str, torch.Tensor] = {}
        self.bar = self.collector = None  # built by start()

    def release(self) -> None:
        """Let another process train this folder (idempotent)."""
        self.run.unlock()

    # -- the cell's own random stream ----------------------------------------------------
    def _get_rng(self) -> dict[str, torch.Tensor]:
        state = {"cpu": torch.get_rng_state()}
        if self.device.type == "cuda":
            state["cuda"] = torch.cuda.get_rng_state(self.device)
        return state

    def _set_rng(self, state: dict[str, torch.Tensor]) -> None:
        torch.set_rng_state(state["cpu"])
        if "cuda" in state:
            torch.cuda.set_rng_state(state["cuda"], self.device)

    @contextlib.contextmanager
    def rng(self) -> Iterator[None]:
        outer = self._get_rng()
        self._set_rng(self._rng_state)
        try:
            yield
        finally:
            self._rng_state = self._get_rng()
            self._set_rng(outer)

    # -- build, resume, first evaluation -------------------------------------------------
    def start(self, guard: PreemptionGuard | None = None) -> bool:
        """Build (or resume) the cell and run its first evaluation; False if `guard` got a
        signal first. Building a large config takes minutes: the signal is checked between
        its phases (training env, evaluation env, first evaluation) and the cell is left
        half built, with nothing written since its last checkpoint, for the trainer to stop."""
        cfg, device = self.cfg, self.device
        if cfg.threads > 0:
            torch.set_num_threads(cfg.threads)
        if cfg.compile_env or cfg.compile_update:
            # Every compiled env shares TorchRL's step_and_maybe_reset code object, whose
            # dynamo cache holds 8 entries; past that, dynamo silently runs it eagerly. A
            # multirun job runs many configs in one process: each run starts from an
            # empty cache, so it computes exactly what it computes alone (the compiled
            # update's loss code is shared across runs alike).
            torch._dynamo.reset()
        self.run.take_over()
        atomic_write_text(self.run.config, OmegaConf.to_yaml(self.config))
        outer = self._get_rng()
        torch.manual_seed(cfg.seed)
        self._rng_state = self._get_rng()
        self._set_rng(outer)
        with self.rng():
            built = self._build(cfg, device, guard)
        if not built:
            return False
        collected = self.n_batches * self.frames_per_batch
        if collected != cfg.budget.total_frames and self.state.frames == 0:
            print(
                f"[budget] budget.total_frames={cfg.budget.total_frames} is not a whole number "
                f"of batches (envs per batch x env.t_limit = {self.frames_per_batch} frames): "
                f"the run collects {self.n_batches} batches = {collected} frames"
            )
        self.bar = tqdm(
            total=self.n_batches * self.frames_per_batch,
            initial=self.state.frames,
            unit="frame",
            disable=not cfg.progress,
            desc=f"{cfg.algo.name} n={cfg.env.n_uavs} s={cfg.seed}",
        )
        return True

    def _build(self, cfg: TrainConfig, device, guard: PreemptionGuard | None) -> bool:
        budget, t_limit = cfg.budget, cfg.env.t_limit
        # -- components --------------------------------------------------------------------
        self.num_envs = collection_envs(cfg)
        self.base_env = make_env(cfg, self.num_envs, cfg.seed, device)
        self.algo = algo = get_algorithm(cfg.algo.name)(cfg.algo, self.base_env)
        env = with_transforms(self.base_env, algo, cfg.compile_env)
        if guard is not None and guard.requested:
            return False
        self.eval_seed = cfg.seed + EVAL_SEED_OFFSET
        self.eval_env = with_transforms(
            make_env(cfg, budget.eval_episodes, self.eval_seed, device), algo, cfg.compile_env
        )
        if guard is not None and guard.requested:
            return False
        self.actor, self.exploration, policy = make_policy(algo, device)
        # -- collector: every batch is num_envs fresh, whole episodes ----------------------
        self.frames_per_batch = self.num_envs * t_limit
        self.n_batches = math.ceil(budget.total_frames / self.frames_per_batch)
        # -- replay buffer: capacity and batch counted in episodes (SPEC §3) ----------------
        # (on-policy learners learn from each batch as collected: `self.rollout`)
        off_policy = algo.learns and not algo.on_policy
        self.buffer = make_replay_buffer(cfg, algo, device) if off_policy else None
        self.rollout = None
        # -- loss, target network, optimizer -----------------------------------------------
        self.loss_module, self.target_updater, self.optimizer = make_learner(
            cfg, algo, self.actor, device
        )
        self.advantage = algo.make_advantage(self.loss_module) if algo.on_policy else None
        # -- logger ------------------------------------------------------------------------
        self.logger = make_logger(cfg, self.run.path)
        # -- resume ------------------------------------------------------------------------
        self.state = Counters()
        checkpoint = self.run.load_checkpoint()
        if checkpoint is not None:
            self.state = Counters(**checkpoint["counters"])
            if algo.learns:
                self.loss_module.load_state_dict(checkpoint["loss"])
                self.optimizer.load_state_dict(checkpoint["optimizer"])
                if self.target_updater is not None:  # on-policy learners keep no target net
                    self.target_updater.counter = checkpoint.get("target_counter", 0)
            buffer_restore(self.buffer, checkpoint["buffer"])
            # The CSVs on disk may run past the checkpoint (written just before a crash
            # stopped its write): from here on they are exactly what it covers.
            self._write_csvs()
            print(f"[resume] {self.run.path} from frame {self.state.frames}")
        self.remaining = self.n_batches - self.state.batches
        self.collector = make_collector(env, policy, self.frames_per_batch, self.remaining, device)
        # Restore the generators after building everything: construction may draw from them.
        if checkpoint is not None:
            torch.set_rng_state(checkpoint["rng"]["torch"])
            self.base_env.set_rng_state(checkpoint["rng"]["env"])
        self.batches = iter(self.collector) if self.remaining > 0 else iter(())
        self.checkpoint_every = budget.checkpoint_every or budget.eval_every
        self.next_checkpoint = self.state.frames + self.checkpoint_every
        self.checkpointed_at = None  # the frame of the last checkpoint this process wrote
        if guard is not None and guard.requested:
            return False
        if not self.state.eval_rows:
            self._evaluate()
        return True

    # -- one batch: collect, (updates by the caller), record ---------------------------------
    def collect(self) -> None:
        """Collect the next batch of episodes into the replay buffer."""
        with self.rng():
            start = time.perf_counter()
            self.epsilon = epsilon_at(self.state.frames, self.cfg)
            if self.exploration is not None:
                self.exploration.eps.fill_(self.epsilon)
            batch = next(self.batches)
            self.state.batches += 1
            self.state.frames += self.frames_per_batch
            if self.algo.on_policy:  # every step, the episodes begun after a reset included
                self.rollout = batch
                self.state.episodes += int(batch.get(("next", "done")).sum())
                self.collect_time = time.perf_counter() - start
                return
            episodes = replay_episodes(batch, self.algo)
            self.collect_time = time.perf_counter() - start
            self.state.episodes += self.num_envs
            if self.algo.learns:
                self.buffer.extend(episodes)

    def updates_due(self) -> int:
        """Gradient updates this batch earns (updates_per_episode, credit carried over)."""
        if not self.algo.learns or self.state.frames < self.cfg.budget.learning_starts:
            return 0
        self.state.update_credit += self.cfg.budget.num_envs * self.cfg.algo.updates_per_episode
        due = math.floor(self.state.update_credit)
        self.state.update_credit -= due
        return due

    def sample(self) -> Batch:
        """One batch from this cell's buffer, as plain tensors (for `algos.training.stacked`)."""
        with self.rng():
            return sample_tensors(self.algo, self.buffer, self.cfg)

    def record(
        self, losses: Sequence[float], update_time: float, guard: PreemptionGuard, mode: str = ""
    ) -> None:
        """Log the batch (`mode`: how its updates ran), evaluate and checkpoint when due (always once `guard` has a signal:
        checked after the evaluation, which a signal may interrupt)."""
        with self.rng():
            state, elapsed = self.state, self.collect_time + update_time
            state.wall_time_s += elapsed
            row = {
                "frames": state.frames,
                "updates": state.updates,
                "loss": sum(losses) / len(losses) if losses else float("nan"),
                "epsilon": self.epsilon,
                "frames_per_s": self.frames_per_batch / max(self.collect_time, 1e-9),
                "updates_per_s": len(losses) / max(update_time, 1e-9),
                "update_mode": mode,
            }
            state.train_rows.append(row)
            self.logger.log(
                {k: v for k, v in row.items() if k not in ("frames", "update_mode")},
                step=state.frames,
                prefix="train",
            )
            last = state.batches == self.n_batches
            if state.frames >= state.next_eval or last:
                self._evaluate()
                found = state.eval_rows[-1]["targets_found"]
                self.bar.set_postfix(eps=f"{self.epsilon:.2f}", found=f"{found:.1f}")
            if state.frames >= self.next_checkpoint or last or guard.requested:
                self._save_checkpoint()
                self.checkpointed_at = state.frames
                self.next_checkpoint = state.frames + self.checkpoint_every
            self.bar.update(self.frames_per_batch)

    def checkpoint_now(self) -> None:
        """Checkpoint at this batch boundary unless `record` just did (a signal arrived
        while other seeds were recorded: every seed stops at the same frame)."""
        if self.checkpointed_at != self.state.frames:
            with self.rng():
                self._save_checkpoint()
            self.checkpointed_at = self.state.frames

    def _evaluate(self) -> None:
        state = self.state
        metrics = evaluate(self.actor, self.eval_env, self.eval_seed, self.cfg.env.t_limit)
        row = {"frames": state.frames, "episodes": state.episodes, "updates": state.updates}
        row["wall_time_s"] = round(state.wall_time_s, 3)
        state.eval_rows.append({**row, **metrics})
        state.next_eval = state.frames + self.cfg.budget.eval_every
        self.logger.log(metrics, step=state.frames, prefix="eval")
        # The best policy so far (the summary's "best" row, first of equals), for the
        # absolute metric of Gorsane et al.: re-evaluated later on 10x the episodes.
        best_key = [metrics["targets_found"], metrics["episode_reward"]]
        if self.algo.learns and (state.best_key is None or best_key > state.best_key):
            state.best_key = best_key
            self.run.save_best_policy(
                {"frames": state.frames, "loss": self.loss_module.state_dict()}
            )

    def _write_csvs(self) -> None:
        write_csv(self.run.eval_csv, EVAL_COLUMNS, self.state.eval_rows)
        write_csv(self.run.train_csv, TRAIN_COLUMNS, self.state.train_rows)

    def _save_checkpoint(self) -> None:
        """The CSVs first, then the checkpoint that covers them: a crash between the two
        leaves CSVs ahead of the checkpoint, which the resume rewrites."""
        learns = self.algo.learns
        self._write_csvs()
        self.run.save_checkpoint(
            {
                "counters": dataclasses.asdict(self.state),
                "loss": self.loss_module.state_dict() if learns else None,
                "optimizer": self.optimizer.state_dict() if learns else None,
                "target_counter": getattr(self.target_updater, "counter", 0),
                "buffer": buffer_snapshot(self.buffer),
                "rng": {
                    "torch": torch.get_rng_state(),
                    "env": self.base_env.get_rng_state(),
                },
            }
        )

    # -- the end ---------------------------------------------------------------------------
    def close(self) -> None:
        if self.bar is not None:  # None: start() stopped before building it
            self.bar.close()
        if self.collector is not None:
            self.collector.shutdown()

    def finish(self) -> dict[str, Any]:
        """Close, write the summary (and the logger's video); return the summary.

        The last batch's `record` checkpointed; the CSVs are written once more from the
        state, so the summary (the finished marker, written last) always has whole CSVs
        under it, whatever a crash cut short before."""
        self.close()
        with self.rng():
            self._write_csvs()
            if self.logger.wants_video:  # the final policy's first evaluation episode
                cfg = self.cfg
                label = f"{cfg.algo.name}, {cfg.env.name}, n={cfg.env.n_uavs}, seed {cfg.seed}"
                frames = evaluation_video(
                    self.actor, self.eval_env, self.eval_seed, cfg.env.t_limit, label
                )
                self.logger.log_video(frames, step=self.state.frames)
            absolute = self._absolute_metric()
        summary = make_summary(self.cfg, self.state, self.device, self.fingerprint)
        if absolute is not None:
            summary["absolute"] = absolute
        if INPUTS_KEY in self.config:
            summary[INPUTS_KEY] = self.config[INPUTS_KEY]
        self.run.write_summary(summary)
        self.logger.finish()
        self.release()
        return summary

    def _absolute_metric(self) -> dict[str, Any] | None:
        """The best policy (a learner's weights at its best evaluation, as `best_policy.pt`
        holds them; a non-learner's only policy) on `budget.absolute_episodes` fresh
        greedy episodes (Gorsane et al.'s absolute metric); None when that is 0."""
        cfg, episodes = self.cfg, self.cfg.budget.absolute_episodes
        if episodes == 0:
            return None
        seed = cfg.seed + ABSOLUTE_SEED_OFFSET
        env = with_transforms(
            make_env(cfg, episodes, seed, self.device), self.algo, cfg.compile_env
        )
        best = self.run.load_best_policy() if self.algo.learns else None
        final = self.loss_module.state_dict() if best is not None else None
        if best is not None:
            final = {key: value.clone() for key, value in final.items()}
            self.loss_module.load_state_dict(best["loss"])
        try:
            metrics = evaluate(self.actor, env, seed, cfg.env.t_limit)
        finally:
            if final is not None:
                self.loss_module.load_state_dict(final)
        policy_frames = best["frames"] if best is not None else self.state.frames
        return {"episodes": episodes, "policy_frames": policy_frames, **metrics}

    def fail(self, error: Exception) -> DivergenceError:
        """Mark the run failed (summary.json status "failed", with the reason); return the
        error to raise. The summary keeps every key a finished one has (metrics of the last
        evaluation); the last checkpoint stays as it was, before the divergence."""
        state = self.state
        reason = f"{error} at update {state.updates + 1} (frame {state.frames})"
        self._write_csvs()
        summary = make_summary(self.cfg, state, self.device, self.fingerprint)
        self.run.write_summary({**summary, "status": "failed", "reason": reason})
        self.close()
        self.release()
        return DivergenceError(f"run {self.run.path} diverged: {reason}")
