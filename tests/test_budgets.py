"""Budget presets: `long` is the default run four times over, on the same schedule."""

from __future__ import annotations

from pathlib import Path

from benchmarks.tune import adopted_defaults
from tests.conftest import compose_config, dry_run_commands, make_dry_run, registry_lists

ROOT = Path(__file__).resolve().parents[1]


def test_long_is_four_default_runs_with_the_same_schedule():
    default = compose_config("budget=default").budget
    long = compose_config("budget=long").budget
    long.validate()
    assert long.name == "long"
    assert long.total_frames == 4 * default.total_frames == 320_000
    assert long.eval_every == 8_000
    # epsilon reaches its floor at the same fraction of the run
    assert long.eps_anneal_frames / long.total_frames == (
        default.eps_anneal_frames / default.total_frames
    )
    # checkpoints at every 5th evaluation, as in the default
    assert long.checkpoint_every / long.eval_every == default.checkpoint_every / default.eval_every
    batch_frames = long.num_envs * compose_config("budget=long").env.t_limit
    assert long.total_frames % batch_frames == 0 and long.eval_every % batch_frames == 0
    for per_batch in ("num_envs", "eval_episodes", "learning_starts"):
        assert getattr(long, per_batch) == getattr(default, per_batch), per_batch


def test_make_results_long_reports_only_rows_with_long_cells():
    """Each variant row the long report asks for has committed cells at that budget: the
    report refuses a variant label without runs, and `make results-long` once asked for
    every `@hparams=search` row of `unknown`, Double DQN's and DQN's included, which never
    ran the long budget (only the long learners' own adoptions are rows there). Once
    PODQN adopts `unknown` values, its committed long variant cell is the
    `,hparams=search` row, which `ABLATION_HPARAMS=search` names (README), and so is
    the PODQN row whose P(improvement) the report gives."""
    hparams = ["ABLATION_HPARAMS=search"] if ("unknown", "podqn") in adopted_defaults() else []
    run = make_dry_run("results-long", *hparams, *registry_lists())
    assert run.returncode == 0, run.stderr
    (report,) = [c for c in dry_run_commands(run) if "benchmarks.report" in c]
    rows, focus = report.split("--algos", 1)[1].split("--focus", 1)
    rows, (focus,) = rows.split(), focus.split()
    assert "dueling_dqn@hparams=search" in rows  # adopted on unknown, a long learner
    # P(improvement) is PODQN's, of the row that holds its long cells (an empty focus
    # once dropped the whole section from aggregate.md)
    assert focus.startswith("podqn") and focus in rows
    for row in {focus, *(r for r in rows if "@" in r)}:
        cells = ROOT / "results" / "grids" / "long" / "unknown" / row / "n4"
        assert list(cells.glob("seed*/summary.json")), f"{row}: no long cells under {cells}"
