"""The committed reports are reports of the committed runs. A report written before a
cell or a registry entry was added leaves rows out of the tables the README quotes (the
`unknown` report once lacked the oracle whose cells were committed); one written before a
cell was retrained quotes numbers no run folder holds."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from algos.registry import ALGORITHMS
from benchmarks.tune import adopted_defaults

ROOT = Path(__file__).resolve().parents[1]
GRIDS = ROOT / "results" / "grids"
KEYS = ["scenario", "algo", "n_uavs", "seed", "budget", "fingerprint", "last_evals"]
# v1's reports (results/default*) predate the run folders and have another layout.
REPORTS = sorted(
    path.parent
    for path in (ROOT / "results").rglob("results.csv")
    if GRIDS not in path.parents and set(KEYS) <= set(pd.read_csv(path, nrows=0).columns)
)
NON_LEARNERS = sorted(name for name, cls in ALGORITHMS.items() if not cls.learns)


def _ids(paths: list[Path]) -> list[str]:
    return [str(p.relative_to(ROOT / "results")) for p in paths]


def _run_folder(row: pd.Series) -> Path:
    return GRIDS / row.budget / row.scenario / row.algo / f"n{row.n_uavs}" / f"seed{row.seed}"


def test_the_committed_reports_are_found():
    expected = {"search", "paper", "unknown", "large", "long", "apf"}
    expected |= {f"ablations/{s}{kind}" for s in ("unknown", "search") for kind in ("", "-memory")}
    assert expected <= set(_ids(REPORTS))


@pytest.mark.parametrize("report", REPORTS, ids=_ids(REPORTS))
def test_every_row_is_a_committed_run_with_that_score(report: Path):
    rows = pd.read_csv(report / "results.csv")
    for row in rows.itertuples():
        folder = _run_folder(row)
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["fingerprint"] == row.fingerprint, folder
        curve = pd.read_csv(folder / "eval.csv")
        score = curve["targets_found"].tail(row.last_evals).mean()
        assert score == pytest.approx(row.last_targets_found, abs=1e-6), folder


@pytest.mark.parametrize("report", REPORTS, ids=_ids(REPORTS))
def test_every_committed_run_of_a_reported_cell_is_in_the_report(report: Path):
    """The report's seeds, for each (scenario, algorithm, UAV count) it shows: a run
    committed later (or a retrained seed) would be missing from its tables."""
    rows = pd.read_csv(report / "results.csv")
    seeds = set(rows["seed"])
    for (scenario, algo, n_uavs, budget), cell in rows.groupby(
        ["scenario", "algo", "n_uavs", "budget"]
    ):
        folders = (GRIDS / budget / scenario / algo / f"n{n_uavs}").glob("seed*/summary.json")
        committed = {int(p.parent.name.removeprefix("seed")) for p in folders} & seeds
        assert committed == set(cell["seed"]), f"{report.name}: {scenario}/{algo}/n{n_uavs}"


@pytest.mark.parametrize("report", REPORTS, ids=_ids(REPORTS))
def test_every_report_has_random_the_references_and_the_oracle(report: Path):
    """The normalised score's ends and the ceiling stand in every table (SPEC §9)."""
    rows = pd.read_csv(report / "results.csv")
    assert set(NON_LEARNERS) <= set(rows["algo"]), sorted(set(NON_LEARNERS) - set(rows["algo"]))


ADOPTED = adopted_defaults()


@pytest.mark.parametrize(("scenario", "algo"), ADOPTED, ids=[f"{s}/{a}" for s, a in ADOPTED])
def test_an_adopting_learners_search_valued_cells_stay_in_its_scenarios_report(scenario, algo):
    """After `--adopt` the learner's committed cells on the scenario are the
    `<algo>@hparams=search` row (benchmarks/rehome.py): the scenario's report shows it
    beside the retrained learner, as `make results-<scenario>` writes it."""
    rows = pd.read_csv(ROOT / "results" / scenario / "results.csv")
    assert {algo, f"{algo}@hparams=search"} <= set(rows["algo"])
