"""Statistics over seeds (benchmarks.report.statistics, benchmarks.report.aggregate) against rliable
called directly on the same scores, and the marl-eval JSON export (benchmarks.report.marl_eval)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmarks.report import aggregate, marl_eval, statistics, table4
from benchmarks.report.build import build_report
from benchmarks.report.sweep_runs import discover_runs
from tests.test_report import learning_curve, make_run

REPS = 300
SCENARIOS = ("paper", "search")
ALGOS = ("random", "dqn", "podqn", "keep_yaw", "prior_seek")
TARGETS = {"random": 7.0, "dqn": 9.0, "podqn": 12.0, "keep_yaw": 10.0, "prior_seek": 13.0}


def rliable_direct(scores, func, reps: int = REPS):
    """rliable's own get_interval_estimates, seeded as the report seeds it."""
    library, _ = statistics.rliable()
    np.random.seed(statistics.SEED)
    points, intervals = library.get_interval_estimates({"x": scores}, func, reps=reps)
    return points["x"], intervals["x"]


def rliable_aggregates(scores: np.ndarray) -> np.ndarray:
    """The four aggregates exactly as rliable's README computes them."""
    _, metrics = statistics.rliable()
    return np.array(
        [
            metrics.aggregate_mean(scores),
            metrics.aggregate_median(scores),
            metrics.aggregate_iqm(scores),
            metrics.aggregate_optimality_gap(scores),
        ]
    )


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two scenarios x UAV counts {3, 4} x 3 seeds (podqn has a 4th seed at n=3 in paper)."""
    root = tmp_path_factory.mktemp("stats_sweep")
    for scenario in SCENARIOS:
        for n in (3, 4):
            for algo, target in TARGETS.items():
                seeds = (0, 1, 2, 3) if (algo, scenario, n) == ("podqn", "paper", 3) else (0, 1, 2)
                for seed in seeds:
                    jitter = 0.7 * ((seed * 7 + n + len(algo)) % 5 - 2)
                    value = float(np.clip(target + jitter + (scenario == "search"), 0, 15))
                    make_run(root, algo, n, seed, final_targets=value, scenario=scenario)
    build_report(root, algos=list(ALGOS), n_uavs=[3, 4], reps=REPS)
    return root


def test_rliable_imports_under_pandas_3_and_is_seeded_reproducibly() -> None:
    values = np.random.default_rng(3).normal(size=(5, 4))
    first = statistics.aggregate_intervals({"a": values}, REPS)
    assert statistics.aggregate_intervals({"a": values}, REPS) == first
    point, interval = rliable_direct(values, rliable_aggregates)
    for i, name in enumerate(statistics.AGGREGATES):
        assert first["a"][name][0] == pytest.approx(point[i], abs=1e-12)
        assert first["a"][name][1:] == pytest.approx(tuple(interval[:, i]), abs=1e-12)


def test_fast_equivalents_agree_with_rliable_metrics() -> None:
    _, metrics = statistics.rliable()
    rng = np.random.default_rng(0)
    for runs_x, runs_y, tasks in ((5, 5, 3), (4, 7, 2), (10, 3, 1)):
        x = rng.integers(0, 6, (runs_x, tasks)).astype(float)  # ties on purpose
        y = rng.integers(0, 6, (runs_y, tasks)).astype(float)
        assert statistics.improvement_probability(x, y) == pytest.approx(
            metrics.probability_of_improvement(x, y), abs=1e-12
        )
        assert statistics.improvement_probability(x, x) == pytest.approx(0.5)
        assert statistics.trimmed_iqm(x.ravel()) == pytest.approx(
            metrics.aggregate_iqm(x), abs=1e-12
        )
    curves = rng.normal(size=(5, 3, 11))
    expected = [metrics.aggregate_iqm(curves[..., step]) for step in range(11)]
    assert statistics.iqm_per_step(curves) == pytest.approx(expected, abs=1e-12)


def test_probability_of_improvement_and_profiles_match_rliable() -> None:
    _, metrics = statistics.rliable()
    rng = np.random.default_rng(1)
    x, y = rng.normal(0.5, 0.3, (5, 4)), rng.normal(0.3, 0.3, (4, 4))
    value, low, high = statistics.probability_of_improvement(x, y, REPS)
    point, interval = rliable_direct([x, y], metrics.probability_of_improvement)
    assert (value, low, high) == pytest.approx((point, *interval.ravel()), abs=1e-12)
    taus = np.linspace(-0.5, 1.5, 41)
    profiles, cis = statistics.performance_profiles({"x": x}, taus, REPS)
    library, _ = statistics.rliable()
    np.random.seed(statistics.SEED)
    expected, expected_cis = library.create_performance_profile({"x": x}, taus, reps=REPS)
    assert profiles["x"] == pytest.approx(expected["x"], abs=1e-12)
    assert cis["x"] == pytest.approx(expected_cis["x"], abs=1e-12)


def test_cell_score_is_the_mean_of_the_last_evaluations(tmp_path: Path) -> None:
    curve = learning_curve(12.0, 0)
    make_run(tmp_path, "dqn", 3, 0, curve=curve)
    build_report(tmp_path, algos=["dqn"], n_uavs=[3], reps=REPS, last_evals=3)
    row = pd.read_csv(tmp_path / "results.csv").iloc[0]
    assert row["last_evals"] == 3
    assert row["last_targets_found"] == pytest.approx(curve["targets_found"].tail(3).mean())
    assert row["final_targets_found"] == pytest.approx(12.0)
    assert row["best_targets_found"] == pytest.approx(curve["targets_found"].max())
    assert np.isnan(row["absolute_targets_found"])  # only with --absolute


def test_table4_cells_match_rliable_on_the_same_scores(sweep: Path) -> None:
    results = pd.read_csv(sweep / "results.csv")
    table = pd.read_csv(sweep / "table4.csv")
    cell = results[
        (results["scenario"] == "paper") & (results["algo"] == "podqn") & (results["n_uavs"] == 3)
    ].sort_values("seed")
    assert len(cell) == 4
    # The table bootstraps a cell's fully measured columns together (rliable's tasks).
    columns = [f"{e}_{m}" for e in table4.EVALUATIONS for m in table4.TABLE_METRICS]
    scores = cell[columns].to_numpy(dtype=float)
    full = [c for c in range(len(columns)) if np.isfinite(scores[:, c]).all()]
    _, interval = rliable_direct(scores[:, full], lambda s: np.mean(s, axis=0))
    _, metrics = statistics.rliable()
    for position, column in enumerate(full):
        evaluation, metric = columns[column].split("_", 1)

        def value(statistic: str, evaluation=evaluation, metric=metric) -> float:
            row = table[
                (table["scenario"] == "paper")
                & (table["n_uavs"] == 3)
                & (table["evaluation"] == evaluation)
                & (table["metric"] == metric)
                & (table["statistic"] == statistic)
            ]
            return float(row["podqn"].item())

        x = scores[:, column]
        if np.ptp(x) > 0:
            assert value("ci_low") == pytest.approx(interval[0, position], abs=1e-9)
            assert value("ci_high") == pytest.approx(interval[1, position], abs=1e-9)
        assert value("iqm") == pytest.approx(metrics.aggregate_iqm(x[:, None]), abs=1e-9)
        assert value("mean") == pytest.approx(x.mean(), abs=1e-9)
        assert value("std") == pytest.approx(x.std(ddof=1), abs=1e-9)


def test_aggregates_match_rliable_on_the_same_scores(sweep: Path) -> None:
    results = pd.read_csv(sweep / "results.csv")
    frame = pd.read_csv(sweep / "aggregate.csv")
    assert list(frame.columns) == list(aggregate.COLUMNS)
    tasks = {f"{s}/n{n}" for s in SCENARIOS for n in (3, 4)}  # per-task P(improvement)
    assert set(frame["scope"]) == {"paper", "search", "all", *tasks}
    assert set(frame[frame["scope"].isin(tasks)]["statistic"]) == {"probability_of_improvement"}

    def matrix(algo: str, scope: str) -> np.ndarray:
        chosen = results[results["algo"] == algo]
        if scope != "all":
            chosen = chosen[chosen["scenario"] == scope]
        per_task = [
            runs.sort_values("seed")["last_normalised_score"].to_numpy()
            for _, runs in chosen.groupby(["scenario", "n_uavs"], sort=True)
        ]
        count = min(len(r) for r in per_task)  # podqn's 4th seed is left out
        return np.stack([r[:count] for r in per_task], axis=1)

    for scope in ("paper", "all"):
        for algo in ("dqn", "podqn", "prior_seek"):
            point, interval = rliable_direct(matrix(algo, scope), rliable_aggregates)
            rows = frame[(frame["scope"] == scope) & (frame["algo"] == algo)]
            rows = rows[rows["versus"].isna()].set_index("statistic")
            for i, name in enumerate(statistics.AGGREGATES):
                assert rows.loc[name, "value"] == pytest.approx(point[i], abs=1e-9)
                assert rows.loc[name, "ci_low"] == pytest.approx(interval[0, i], abs=1e-9)
                assert rows.loc[name, "ci_high"] == pytest.approx(interval[1, i], abs=1e-9)
    podqn_all = frame[(frame["scope"] == "all") & (frame["algo"] == "podqn")]
    assert podqn_all["runs_left_out"].iloc[0] == 1 and podqn_all["n_tasks"].iloc[0] == 4
    _, metrics = statistics.rliable()
    for other in ("dqn", "random", "prior_seek"):
        x, y = matrix("podqn", "all"), matrix(other, "all")
        point, interval = rliable_direct([x, y], metrics.probability_of_improvement)
        row = frame[
            (frame["statistic"] == "probability_of_improvement") & (frame["versus"] == other)
        ]
        row = row[row["scope"] == "all"].iloc[0]
        assert row["value"] == pytest.approx(point, abs=1e-9)
        assert (row["ci_low"], row["ci_high"]) == pytest.approx(tuple(interval.ravel()), abs=1e-9)
    # Per task: rliable on that one task's runs (podqn's 4 runs at paper n=3, none left out).
    one_task = frame[(frame["scope"] == "paper/n3") & (frame["versus"] == "dqn")].iloc[0]
    x = results[(results.algo == "podqn") & (results.scenario == "paper") & (results.n_uavs == 3)]
    x = x.sort_values("seed")["last_normalised_score"].to_numpy()[:, None]
    y = matrix("dqn", "paper")[:, :1]  # tasks in order: (paper, 3) first
    point, interval = rliable_direct([x, y], metrics.probability_of_improvement)
    assert (one_task["n_tasks"], one_task["n_runs"], one_task["runs_left_out"]) == (1, 7, 0)
    assert one_task["value"] == pytest.approx(point, abs=1e-9)
    assert (one_task["ci_low"], one_task["ci_high"]) == pytest.approx(
        tuple(interval.ravel()), abs=1e-9
    )
    markdown = (sweep / "aggregate.md").read_text()
    assert "### Probability of improvement of PODQN" in markdown
    assert "| all | DQN |" in markdown and "| paper/n3 | DQN |" in markdown
    assert "gap from the best reference" not in markdown  # no ceiling row in this sweep


def test_the_gap_closed_to_the_ceiling_is_each_runs_share_of_it() -> None:
    """Normalised scores (best reference = 1 in every task) by hand: at n=3 the oracle's
    mean is 3, so a run at 2 closes half the gap and one at 1.5 a quarter; at n=4 the
    oracle is not above the best reference, so that task has no gap to close."""
    scores = {
        ("random", 3): [0.0, 0.0], ("lawnmower", 3): [0.8, 1.2], ("oracle", 3): [3.0, 3.0],
        ("podqn", 3): [2.0, 1.5], ("random", 4): [0.0, 0.0], ("lawnmower", 4): [1.0, 1.0],
        ("oracle", 4): [1.0, 1.0], ("podqn", 4): [0.5, 0.9],
    }  # fmt: skip
    results = pd.DataFrame(
        [
            {"algo": algo, "scenario": "unknown", "n_uavs": n, "seed": seed,
             "last_normalised_score": value}
            for (algo, n), values in scores.items()
            for seed, value in enumerate(values)
        ]
    )  # fmt: skip
    algos = ["random", "lawnmower", "oracle", "podqn"]
    frame = aggregate.aggregate_frame(results, ["unknown"], algos, "podqn", REPS)
    gaps = frame[frame["statistic"] == "gap_closed"].set_index(["scope", "algo"])
    assert set(gaps["versus"]) == {"oracle"}
    assert set(gaps.index) == {(scope, a) for scope in ("unknown", "unknown/n3")
                               for a in ("random", "lawnmower", "podqn")}  # fmt: skip
    podqn = gaps.loc[("unknown", "podqn")]
    assert podqn["value"] == pytest.approx(0.375) and podqn["n_tasks"] == 1
    assert podqn["ci_low"] >= 0.25 - 1e-12 and podqn["ci_high"] <= 0.5 + 1e-12
    assert gaps.loc[("unknown/n3", "lawnmower"), "value"] == pytest.approx(0.0)
    assert gaps.loc[("unknown/n3", "random"), "value"] == pytest.approx(-0.5)
    # P(improvement) per task as well: podqn above every lawnmower run at n=3, below at n=4.
    improvement = frame[frame["statistic"] == "probability_of_improvement"]
    by_scope = improvement[improvement["versus"] == "lawnmower"].set_index("scope")["value"]
    assert by_scope["unknown/n3"] == pytest.approx(1.0)
    assert by_scope["unknown/n4"] == pytest.approx(0.0)
    assert by_scope["unknown"] == pytest.approx(0.5)
    text = aggregate.aggregate_markdown(frame, algos, 5, REPS, "podqn")
    assert "### Share of the gap from the best reference to the Oracle closed" in text
    assert "| PODQN | 0.38 [" in text and "| unknown | unknown/n3 |" in text


def test_rliable_figures_are_written(sweep: Path) -> None:
    for name in ("performance_profile.png", "sample_efficiency.png"):
        assert (sweep / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (sweep / name).stat().st_size > 40_000


def test_marl_eval_json_follows_the_schema_and_round_trips(sweep: Path) -> None:
    text = (sweep / marl_eval.FILE_NAME).read_text()
    document = json.loads(text)
    marl_eval.validate(document)
    assert list(document) == ["uav_search"]
    tasks = document["uav_search"]
    assert sorted(tasks) == ["paper_n3", "paper_n4", "search_n3", "search_n4"]
    assert sorted(tasks["paper_n3"]) == sorted(ALGOS)
    assert sorted(tasks["paper_n3"]["podqn"]) == ["run_0", "run_1", "run_2", "run_3"]
    run = tasks["search_n4"]["dqn"]["run_2"]
    curve = pd.read_csv(sweep / "search" / "dqn" / "n4" / "seed2" / "eval.csv")
    assert [k for k in run] == [f"step_{i}" for i in range(len(curve))]  # no absolute here
    for i, row in curve.iterrows():
        step = run[f"step_{i}"]
        assert step["step_count"] == row["frames"]
        assert step["targets_found"] == [pytest.approx(row["targets_found"])]
        assert step["episode_reward"] == [pytest.approx(row["episode_reward"])]
    # Round trip: what the file holds is what export builds, and re-serialises the same.
    runs = [r for r in discover_runs(sweep) if r.key.algo in ALGOS]
    assert json.loads(marl_eval.dumps(marl_eval.export(runs))) == document
    assert marl_eval.dumps(document).decode() == text


def test_marl_eval_absolute_metrics_and_schema_errors() -> None:
    document = {
        "uav_search": {
            "search_n3": {
                "podqn": {
                    "run_0": {
                        "step_0": {"step_count": 0, "targets_found": [3.0]},
                        "step_1": {"step_count": 800, "targets_found": [9.5]},
                        "absolute_metrics": {"targets_found": [10.0]},
                    }
                }
            }
        }
    }
    marl_eval.validate(document)
    assert json.loads(marl_eval.dumps(document)) == document
    run = document["uav_search"]["search_n3"]["podqn"]["run_0"]
    broken = [
        (lambda d: d.clear(), "<root>"),
        (lambda d: run["step_0"].pop("step_count"), "step_count"),
        (lambda d: run["step_1"].update(step_count=-1), "step_count"),
        (lambda d: run["step_1"].update(targets_found=9.5), "non-empty list"),
        (lambda d: run["absolute_metrics"].update(targets_found=["x"]), "not a number"),
        (lambda d: run.update(step_x={"step_count": 1}), "step_<i>"),
        (lambda d: d["uav_search"]["search_n3"]["podqn"].update(seed0={}), "run_<n>"),
    ]
    for damage, problem in broken:
        copy = json.loads(json.dumps(document))
        run = copy["uav_search"]["search_n3"]["podqn"]["run_0"]
        damage(copy)
        with pytest.raises(ValueError, match=problem):
            marl_eval.validate(copy)
