"""The one training loop shared by every algorithm, for one seed or several side by side.

collect B whole episodes -> store them -> gradient updates -> target update ->
epsilon schedule -> periodic greedy evaluation -> checkpoint.

Every batch starts from fresh episodes (the collector resets at each iteration), so
the state between two batches is just networks, optimizer, replay buffer and random
generators: a checkpoint there resumes bit-exactly.

`train_seeds` runs S >= 1 cells that differ only in the seed in one process: each keeps
its own env, collector, buffer, exploration and RNG stream (a `Cell`), and their
gradient updates run as one update (`algos.training.stacked`, vmapped over seeds when S > 1), so
each seed's run folder is the one a single run of that seed writes. `train` is S = 1.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

from algos.training.cell import Cell
from algos.training.components import DivergenceError
from algos.training.on_policy import ppo_update
from algos.training.preemption import PreemptionGuard
from algos.training.stacked import SeedsDiverged, StackedUpdate, stack_batches
from conf.schema import TrainConfig

__all__ = ["train", "train_seeds"]


def train(cfg: TrainConfig, run_path) -> dict[str, Any]:
    """Run (or resume, or skip) one benchmark cell; return its summary.

    `cfg` is the typed config object (`OmegaConf.to_object` of the Hydra config). The
    one seed trains through the same update as seeds side by side (`train_seeds` with
    S = 1). SIGUSR2 / SIGTERM make it checkpoint at the next batch boundary and raise
    `algos.training.preemption.Preempted`; the previous signal handlers are back afterwards.
    """
    return train_seeds(dataclasses.replace(cfg, seeds=[]), {cfg.seed: run_path})[cfg.seed]


def train_seeds(cfg: TrainConfig, run_paths: dict[int, Any]) -> dict[int, dict[str, Any]]:
    """Train `cfg` once per seed in `run_paths` ({seed: folder}) side by side; summaries.

    Finished seeds are skipped; the rest must be at the same point (fresh, or all
    interrupted together by a signal) and otherwise run one after another. A seed that
    diverges is marked failed and leaves the stack; the others go on, and a
    `DivergenceError` naming the failed runs is raised at the end.
    """
    summaries: dict[int, dict[str, Any]] = {}
    cells: dict[int, Cell] = {}
    try:
        with PreemptionGuard() as guard:
            for seed, path in run_paths.items():
                cell = Cell(dataclasses.replace(cfg, seed=seed, seeds=[]), path, len(run_paths))
                if cell.finished is not None:
                    summaries[seed] = cell.finished
                else:
                    cells[seed] = cell
                    if not cell.start(guard) or guard.requested:
                        _stop_before_training(cells, guard)
            if len({cell.state.batches for cell in cells.values()}) > 1:
                print("[seeds] resumed seeds are at different points: training them one by one")
                for seed, cell in cells.items():
                    cell.close()
                    cell.release()
                    summaries[seed] = train(dataclasses.replace(cfg, seed=seed), cell.run.path)
                return summaries
            _train_side_by_side(cells, summaries, guard)
    finally:
        for cell in cells.values():
            cell.release()
    return summaries


def _train_side_by_side(
    cells: dict[int, Cell], summaries: dict[int, Any], guard: PreemptionGuard
) -> None:
    """The cells' batches in lockstep, their updates as one (vmapped if S > 1)."""
    active = list(cells.values())
    if active and active[0].algo.on_policy:
        _train_on_policy(cells, summaries, guard)
        return
    failures = []
    stack = _stack(active)
    for _ in range(active[0].remaining if active else 0):
        for cell in active:
            cell.collect()
        start = time.perf_counter()
        losses: dict[Cell, list[float]] = {cell: [] for cell in active}
        due = {cell.updates_due() for cell in active}  # the same credit for every seed
        assert len(due) <= 1, due
        for _ in range(due.pop() if due else 0):
            batches = [cell.sample() for cell in active]
            try:
                step_losses = stack.step(stack_batches(batches))
            except SeedsDiverged as diverged:
                failures += _drop_failed(stack, active, diverged)
                keep = [i for i in range(len(active)) if i not in diverged.seeds]
                active, batches = [active[i] for i in keep], [batches[i] for i in keep]
                stack = _stack(active)
                if not active:
                    break
                step_losses = stack.step(stack_batches(batches))
            for cell, value in zip(active, step_losses, strict=True):
                cell.state.updates += 1
                losses[cell].append(value)
        update_time = (time.perf_counter() - start) / max(len(active), 1)
        for index, cell in enumerate(active):
            if stack is not None:
                stack.export(index, cell.loss_module, cell.optimizer, cell.target_updater)
            cell.record(losses[cell], update_time, guard, stack.mode if stack else "")
        _stop_if_requested(active, guard)
    _finish(cells, active, summaries, failures)


def _train_on_policy(
    cells: dict[int, Cell], summaries: dict[int, Any], guard: PreemptionGuard
) -> None:
    """On-policy learners (`algos.training.on_policy`): each seed learns from the batch it
    just collected, seed after seed, batch by batch (lockstep, so a signal stops every
    seed at the same frame)."""
    failures, active = [], list(cells.values())
    for _ in range(active[0].remaining if active else 0):
        for cell in list(active):
            cell.collect()
            start = time.perf_counter()
            try:
                with cell.rng():
                    losses = ppo_update(cell)
            except DivergenceError as error:
                failures.append(str(cell.fail(error)))
                active.remove(cell)
                continue
            cell.state.updates += len(losses)
            cell.record(losses, time.perf_counter() - start, guard, "on-policy")
        _stop_if_requested(active, guard)
    _finish(cells, active, summaries, failures)


def _stop_if_requested(active: list[Cell], guard: PreemptionGuard) -> None:
    """After a signal: checkpoint every seed at this batch boundary, then stop."""
    if not guard.requested or not active:
        return
    for cell in active:
        cell.checkpoint_now()
        cell.close()
    where = ", ".join(str(cell.run.path) for cell in active)
    guard.stop(f"checkpoint at frame {active[0].state.frames} in {where}; rerun to resume")


def _finish(cells: dict[int, Cell], active: list[Cell], summaries: dict[int, Any], failures):
    for seed, cell in cells.items():
        if cell in active:
            summaries[seed] = cell.finish()
    if failures:
        raise DivergenceError("; ".join(failures))


def _stop_before_training(cells: dict[int, Cell], guard: PreemptionGuard) -> None:
    """A signal while cells were built or evaluated first: stop before any batch. Nothing
    was trained since the cells' last checkpoints (if any), so none is written: the rerun
    builds them again and goes on exactly as an uninterrupted run would."""
    for cell in cells.values():
        cell.close()
    where = ", ".join(str(cell.run.path) for cell in cells.values())
    guard.stop(f"stopped before the first batch in {where}; rerun to resume")


def _stack(cells: list[Cell]) -> StackedUpdate | None:
    """One vmapped update over the cells' learners (None for non-learners)."""
    if not cells or not cells[0].algo.learns:
        return None
    return StackedUpdate(
        cells[0].algo,
        cells[0].cfg,
        [cell.loss_module for cell in cells],
        [cell.optimizer for cell in cells],
        [cell.target_updater for cell in cells],
        stack=cells[0].cfg.stack_update,
        compile=cells[0].cfg.compile_update,
    )


def _drop_failed(stack: StackedUpdate, cells: list[Cell], diverged: SeedsDiverged) -> list:
    """Hand every cell its state from before the failed update; mark the diverged ones
    failed (their summaries); return what failed (run folder, reason, update) for each."""
    failed = []
    for index, cell in enumerate(cells):
        stack.export(index, cell.loss_module, cell.optimizer, cell.target_updater)
        if index in diverged.seeds:
            loss, norm = diverged.losses[index], diverged.norms[index]
            error = DivergenceError(f"non-finite loss {loss} / gradient norm {norm}")
            failed.append(str(cell.fail(error)))
    return failed
