"""What a finished cell reports: its summary.json.

`algos.training.cell.Cell.finish` writes it once training is over (with the absolute metric
under "absolute"); `make_summary` also writes a failed run's summary (`Cell.fail`),
which keeps every key a finished one has.
"""

from __future__ import annotations

from typing import Any

from algos.training.run_folder import machine, versions
from conf.run_format import summary_metrics


def make_summary(cfg, state, device, cell_fingerprint: str) -> dict[str, Any]:
    """summary.json of a run from its config and counters: the finished marker, its final
    and best evaluation, what ran it where."""
    rows = state.eval_rows
    final, best = summary_metrics(rows)
    return {
        "status": "finished",
        "fingerprint": cell_fingerprint,
        "scenario": cfg.env.name,
        "algo": cfg.algo.name,
        "n_uavs": cfg.env.n_uavs,
        "seed": cfg.seed,
        "budget": cfg.budget.name,
        "frames": state.frames,
        "evaluations": len(rows),
        "batches": len(state.train_rows),
        "episodes": state.episodes,
        "updates": state.updates,
        "wall_time_s": round(state.wall_time_s, 3),
        "device": str(device),
        "final": final,
        "best": best,
        "versions": versions(),
        "machine": machine(device),
    }
