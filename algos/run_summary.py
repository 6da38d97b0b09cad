"""What a finished cell reports: its summary.json, and the absolute metric in it.

`algos.cell.Cell.finish` writes them once training is over; `make_summary` also writes a
failed run's summary (`Cell.fail`), which keeps every key a finished one has.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from algos.components import ABSOLUTE_SEED_OFFSET, make_env, with_transforms
from algos.evaluation import evaluate
from algos.run_folder import METRICS, machine, versions

if TYPE_CHECKING:  # annotations only: algos.cell calls these
    from algos.cell import Cell


def make_summary(cfg, state: dict[str, Any], device, cell_fingerprint: str) -> dict[str, Any]:
    """summary.json of a run from its config and counters: the finished marker, its final
    and best evaluation, what ran it where."""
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
        "evaluations": len(rows),
        "batches": len(state["train_rows"]),
        "episodes": state["episodes"],
        "updates": state["updates"],
        "wall_time_s": round(state["wall_time_s"], 3),
        "device": str(device),
        "final": final,
        "best": {k: best_row[k] for k in METRICS},
        "versions": versions(),
        "machine": machine(device),
    }


def absolute_metric(cell: Cell) -> dict[str, Any] | None:
    """The best policy (a learner's weights at its best evaluation, as `best_policy.pt`
    holds them; a non-learner's only policy) on `budget.absolute_episodes` fresh
    greedy episodes (Gorsane et al.'s absolute metric); None when that is 0."""
    cfg, episodes = cell.cfg, cell.cfg.budget.absolute_episodes
    if episodes == 0:
        return None
    seed = cfg.seed + ABSOLUTE_SEED_OFFSET
    env = with_transforms(make_env(cfg, episodes, seed, cell.device), cell.algo, cfg.compile_env)
    best = cell.run.load_best_policy() if cell.algo.learns else None
    final = cell.loss_module.state_dict() if best is not None else None
    if best is not None:
        final = {key: value.clone() for key, value in final.items()}
        cell.loss_module.load_state_dict(best["loss"])
    try:
        metrics = evaluate(cell.actor, env, seed, cfg.env.t_limit)
    finally:
        if final is not None:
            cell.loss_module.load_state_dict(final)
    policy_frames = best["frames"] if best is not None else cell.state["frames"]
    return {"episodes": episodes, "policy_frames": policy_frames, **metrics}
