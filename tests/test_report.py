"""The sweep report (benchmarks.report, benchmarks.report.plots) on fabricated run folders."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.figure import Figure
from omegaconf import OmegaConf

from algos.registry import ALGORITHMS
from benchmarks.report import build as report
from benchmarks.report import cli, plots, statistics, table4
from benchmarks.report.build import build_report
from benchmarks.report.cli import main
from benchmarks.report.paper_numbers import ALGOS, N_UAVS, TABLE4
from benchmarks.report.sweep_runs import CorruptRunError
from conf.run_identity import fingerprint as config_fingerprint
from conf.scenario_label import preset_env

ROOT = Path(__file__).resolve().parents[1]
BEST_ORDER = ["targets_found", "episode_reward"]  # conf.run_format.summary_metrics' best row
EVAL_FRAMES = tuple(range(0, 10_001, 1_000))
REPS = 200  # bootstrap resamples: enough to test the plumbing, fast on two cores
PAPER_SEVEN = ("random", "dqn", "double_dqn", "dueling_dqn", "vdn", "qmix", "podqn")

# SPEC §5, copied verbatim: the paper column must match this transcription.
SPEC_TABLE4 = """
| 3 | 7.3 / -74.35 | 5.9 / -489.5 | 6.00 / -429.0 | 4.8 / -1479 | 8.50 / -451.0 | 12.35 / -348.5 | 15.0 / 1248.05 |
| 4 | 7.85 / -61.2 | 8.55 / -1336 | 10.4 / -226 | 12.55 / -1219.5 | 10.9 / 27 | 13.7 / -790 | 14.9 / 1237 |
| 5 | 13.35 / -56.6 | 6.3 / -2446 | 10.4 / -384 | 15 / 1210.95 | 14 / -348 | 14.25 / -207.55 | 15.0 / 1443 |
"""


def learning_curve(
    final_targets: float, seed: int, frames: Sequence[int] = EVAL_FRAMES
) -> pd.DataFrame:
    """A plausible eval.csv: targets rise from ~3 towards `final_targets`, reward follows."""
    rng = np.random.default_rng(seed)
    x = np.asarray(frames, dtype=float)
    progress = 1 - np.exp(-3 * x / max(x[-1], 1.0))
    targets = 3 + (final_targets - 3) * progress + rng.normal(0, 0.4, x.size) * (x > 0)
    targets[-1] = final_targets
    targets = np.clip(targets, 0, 15)
    return pd.DataFrame(
        {
            "frames": frames,
            "episodes": (x // 50).astype(int),
            "updates": (x // 4).astype(int),
            "wall_time_s": x / 500,
            "targets_found": targets,
            "episode_reward": 100 * targets - 600,
            "success_rate": np.clip((targets - 14) / 1, 0, 1),
            "episode_length": 50 - 20 * np.clip((targets - 14), 0, 1),
        }
    )


def make_run(
    sweep: Path,
    algo: str,
    n_uavs: int,
    seed: int,
    *,
    final_targets: float = 8.0,
    curve: pd.DataFrame | None = None,
    status: str | None = "finished",
    budget: str = "smoke",
    scenario: str = "paper",
    fingerprint: str | None = None,
    env: dict | None = None,
    algo_config: dict | None = None,
) -> Path:
    """Fabricate one run folder in the training side's exact layout; returns the folder.

    config.yaml holds the scenario's preset env (where it names one) updated by `env`,
    and `algo_config` under `algo`; summary.json its fingerprint unless `fingerprint`
    says otherwise. `final` in summary.json is the curve's last row; `best` is its
    best-targets row. `status=None` writes no summary.json (an interrupted run).
    """
    run_dir = sweep / scenario / algo / f"n{n_uavs}" / f"seed{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    curve = learning_curve(final_targets, seed) if curve is None else curve
    base = scenario.split("@")[0]
    preset = preset_env(base) or {"env": {"name": base}}
    config = {
        "algo": {"name": algo.split("@")[0], **(algo_config or {})},
        "env": {**preset["env"], **(env or {}), "n_uavs": n_uavs},
        "seed": seed,
        "budget": {"name": budget},
    }
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(config))
    curve.to_csv(run_dir / "eval.csv", index=False)
    pd.DataFrame(
        {
            "frames": curve["frames"],
            "updates": curve["updates"],
            "loss": 0.1,
            "epsilon": 0.05,
            "frames_per_s": 900.0,
            "updates_per_s": 200.0,
        }
    ).to_csv(run_dir / "train.csv", index=False)
    (run_dir / "checkpoint.pt").write_bytes(b"\0")
    if status is None:
        return run_dir
    metrics = [m for m in report.METRICS if m in curve]  # others read as NaN
    last = curve.iloc[-1]
    order = [c for c in BEST_ORDER if c in curve]
    best = curve.loc[max(curve.index, key=lambda i: tuple(curve.loc[i, order]))]
    summary = {
        "status": status,
        "scenario": scenario.split("@")[0],
        "fingerprint": fingerprint or config_fingerprint(config),
        "algo": algo.split("@")[0],
        "n_uavs": n_uavs,
        "seed": seed,
        "budget": budget,
        "frames": int(last["frames"]),
        "episodes": int(last["episodes"]),
        "updates": int(last["updates"]),
        "wall_time_s": float(last["wall_time_s"]),
        "device": "cpu",
        "final": {m: float(last[m]) for m in metrics},
        "best": {m: float(best[m]) for m in metrics},
        "versions": {
            "torch": "2.15.0",
            "torchrl": "0.15.0",
            "tensordict": "0.15.7",
            "python": "3.11.9",
            "uav_search_bench": "0.1.0",
        },
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return run_dir


def make_full_sweep(sweep: Path, seeds: Sequence[int] = (0, 1, 2)) -> None:
    """Every algo x n_uavs x seed; final targets differ per algo so cells are distinct."""
    for a, algo in enumerate(ALGOS):
        for n in N_UAVS:
            for seed in seeds:
                make_run(sweep, algo, n, seed, final_targets=6 + a + 0.5 * (n - 3) + 0.3 * seed)


def table_cell(
    table: pd.DataFrame,
    n: int,
    metric: str,
    statistic: str,
    algo: str,
    scenario: str = "paper",
    evaluation: str = "final",
) -> float:
    """One value of table4.csv as read back from disk (by default of final evaluations)."""
    row = table[
        (table["scenario"] == scenario)
        & (table["n_uavs"] == n)
        & (table["evaluation"] == evaluation)
        & (table["metric"] == metric)
        & (table["statistic"] == statistic)
    ]
    assert len(row) == 1
    return float(row[algo].iloc[0])


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk."""
    header = path.read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", header[16:24])


@pytest.fixture(scope="module")
def full_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A complete 7 x 3 x 3-seed sweep, reported once into its own folder."""
    sweep = tmp_path_factory.mktemp("sweep")
    make_full_sweep(sweep)
    build_report(sweep, reps=REPS)
    return sweep


def test_results_csv_has_one_row_per_finished_run(full_report: Path) -> None:
    results = pd.read_csv(full_report / "results.csv")
    assert list(results.columns) == list(report.RESULT_COLUMNS)
    assert len(results) == len(ALGOS) * len(N_UAVS) * 3
    assert not results.duplicated(["algo", "n_uavs", "seed"]).any()
    row = results[(results["algo"] == "podqn") & (results["n_uavs"] == 4) & (results["seed"] == 1)]
    assert row["final_targets_found"].item() == pytest.approx(6 + 6 + 0.5 + 0.3)
    assert row["torch_version"].item() == "2.15.0"
    assert row["budget"].item() == "smoke"


def test_table4_covers_every_cell_of_a_complete_grid(full_report: Path) -> None:
    table = pd.read_csv(full_report / "table4.csv")
    assert list(table.columns) == [
        "scenario",
        "n_uavs",
        "evaluation",
        "metric",
        "statistic",
        *ALGOS,
    ]
    assert len(table) == len(N_UAVS) * len(table4.EVALUATIONS) * len(table4.TABLE_METRICS) * len(
        table4.STATISTICS
    )
    # Absolute metrics need --absolute; the normalised score needs references (none here);
    # the fabricated curves lack the out-of-bounds and collision counts (they read as NaN).
    measured = table[
        (table["evaluation"] != "absolute") & table["metric"].isin(learning_curve(8.0, 0).columns)
    ]
    seeds = measured[measured["statistic"] == "n_seeds"]
    assert (seeds[list(ALGOS)] == 3).all().all()
    means = measured[measured["statistic"] == "mean"]
    assert not means[list(ALGOS)].isna().any().any()
    missing = (full_report / "missing.txt").read_text().splitlines()
    assert [line for line in missing if not line.startswith("#")] == []


def test_paper_column_matches_spec(full_report: Path) -> None:
    table = pd.read_csv(full_report / "table4.csv")
    for line in SPEC_TABLE4.strip().splitlines():
        n_text, *cells = (c.strip() for c in line.strip("|").split("|"))
        for algo, cell in zip(PAPER_SEVEN, cells, strict=True):
            targets, reward = (float(v) for v in cell.split("/"))
            n = int(n_text)
            assert TABLE4["targets_found"][n][algo] == targets
            assert TABLE4["episode_reward"][n][algo] == reward
            assert table_cell(table, n, "targets_found", "paper", algo) == targets
            assert table_cell(table, n, "episode_reward", "paper", algo) == reward
    no_paper = table[(table["statistic"] == "paper") & (table["metric"] == "success_rate")]
    assert no_paper[list(ALGOS)].isna().all().all()


def test_table4_mean_std_ci_iqm_on_known_values(tmp_path: Path) -> None:
    values = [12.0, 14.0, 15.0, 13.0]
    for seed, value in enumerate(values):
        make_run(tmp_path, "podqn", 3, seed, final_targets=value)
    for seed in range(4):
        make_run(tmp_path, "dqn", 3, seed, final_targets=7.5)  # identical seeds
    build_report(tmp_path, algos=["dqn", "podqn"], n_uavs=[3], reps=REPS)
    table = pd.read_csv(tmp_path / "table4.csv")
    mean = table_cell(table, 3, "targets_found", "mean", "podqn")
    assert mean == pytest.approx(np.mean(values))
    assert table_cell(table, 3, "targets_found", "std", "podqn") == pytest.approx(
        np.std(values, ddof=1)
    )
    low = table_cell(table, 3, "targets_found", "ci_low", "podqn")
    high = table_cell(table, 3, "targets_found", "ci_high", "podqn")
    assert min(values) <= low < mean < high <= max(values)
    assert table_cell(table, 3, "targets_found", "iqm", "podqn") == pytest.approx(13.5)  # (13+14)/2
    for statistic in ("mean", "ci_low", "ci_high", "iqm"):
        assert table_cell(table, 3, "targets_found", statistic, "dqn") == 7.5
    assert table_cell(table, 3, "targets_found", "std", "dqn") == 0.0


def test_iqm_trims_a_quarter_from_each_end() -> None:
    (stats,) = statistics.cell_statistics(np.array([1, 2, 3, 4, 5, 6, 7, 100]), REPS)
    assert stats["iqm"] == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert stats["mean"] == pytest.approx(16.0)


def test_single_seed_collapses_ci_and_leaves_std_empty(tmp_path: Path) -> None:
    make_run(tmp_path, "vdn", 5, 0, final_targets=9.25)
    result = build_report(tmp_path, algos=["vdn"], n_uavs=[5], reps=REPS)
    table = pd.read_csv(tmp_path / "table4.csv")
    for statistic in ("mean", "ci_low", "ci_high", "iqm"):
        assert table_cell(table, 5, "targets_found", statistic, "vdn") == 9.25
    assert np.isnan(table_cell(table, 5, "targets_found", "std", "vdn"))
    assert "9.25 ± n/a [9.25, 9.25]" in result.markdown


def test_bootstrap_is_reproducible_and_leaves_numpy_alone() -> None:
    values = np.array([[3.0], [9.0], [4.0], [11.0], [6.0]])
    np.random.seed(5)
    before = np.random.get_state()[1].copy()
    first = statistics.cell_statistics(values, REPS)
    assert (np.random.get_state()[1] == before).all()  # the global RNG is restored
    assert statistics.cell_statistics(values, REPS) == first


def test_a_scenarios_report_expects_only_that_scenarios_uav_counts_and_variants(
    tmp_path: Path,
) -> None:
    """One folder holds every grid: `large`'s 10-UAV cells and a variant trained on another
    scenario are not expected runs of a report asked for `paper` alone."""
    for seed in (0, 1):
        make_run(tmp_path, "dqn", 3, seed, scenario="paper")
        make_run(tmp_path, "dqn", 10, seed, scenario="large")
        make_run(tmp_path, "podqn@algo.front_end=linear", 3, seed, scenario="large")
    build_report(tmp_path, scenarios=["paper"], reps=REPS)
    listed = (tmp_path / "missing.txt").read_text()
    expected = len(ALGOS) * len(N_UAVS) * 2
    assert listed.startswith(f"# {expected - 2} of {expected} expected runs not finished")
    assert "n10" not in listed and "front_end" not in listed


def test_missing_and_partial_runs_are_reported_by_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for algo in ("dqn", "podqn"):
        for seed in (0, 1):
            make_run(tmp_path, algo, 3, seed)
    make_run(tmp_path, "podqn", 3, 2, status=None)  # interrupted: no summary.json
    make_run(tmp_path, "dqn", 3, 2, status="running")
    (tmp_path / "paper" / "qmix" / "n3" / "seed0").mkdir(parents=True)  # created, nothing written
    build_report(tmp_path, n_uavs=[3], reps=REPS)
    err = capsys.readouterr().err
    listed = (tmp_path / "missing.txt").read_text()
    for name in (
        "paper/podqn/n3/seed2",
        "paper/dqn/n3/seed2",
        "paper/qmix/n3/seed0",
        "paper/vdn/n3/seed1",
        "paper/random/n3/seed0",
    ):
        assert name in err
        assert name in listed
    assert "partial  paper/podqn/n3/seed2  no summary.json" in listed
    assert "missing  paper/vdn/n3/seed1  no run folder" in listed
    expected = len(ALGOS) * 3
    assert listed.startswith(f"# {expected - 4} of {expected} expected runs not finished")
    results = pd.read_csv(tmp_path / "results.csv")
    assert len(results) == 4
    table = pd.read_csv(tmp_path / "table4.csv")
    assert table_cell(table, 3, "targets_found", "n_seeds", "podqn") == 2
    assert table_cell(table, 3, "targets_found", "n_seeds", "vdn") == 0
    assert np.isnan(table_cell(table, 3, "targets_found", "mean", "vdn"))
    assert "| VDN | — | — | — | 8.5 |" in (tmp_path / "table4.md").read_text()


@pytest.mark.parametrize(
    ("damage", "problem"),
    [
        (lambda d: (d / "summary.json").write_text("{not json"), "not valid JSON"),
        (lambda d: _edit_summary(d, lambda s: s.pop("final")), "lacks required key 'final'"),
        (
            lambda d: _edit_summary(d, lambda s: s["best"].pop("targets_found")),
            "best.targets_found",
        ),
        (
            lambda d: _edit_summary(d, lambda s: s["final"].update(targets_found=float("nan"))),
            "nan",
        ),
        (lambda d: _edit_summary(d, lambda s: s.update(n_uavs="4")), "'n_uavs' is '4'"),
        (lambda d: _edit_summary(d, lambda s: s["versions"].pop("torchrl")), "versions.torchrl"),
        (
            lambda d: _edit_summary(d, lambda s: s.update(seed=7)),
            "describes run paper/qmix/n4/seed7",
        ),
        (lambda d: (d / "eval.csv").unlink(), "eval.csv is missing"),
        (lambda d: _drop_eval_column(d, "targets_found"), "lacks column(s) targets_found"),
        (lambda d: (d / "eval.csv").write_text("frames,episodes\n"), "lacks column(s)"),
        (lambda d: (d / "eval.csv").write_text(""), "cannot be parsed"),
        (lambda d: _corrupt_eval_value(d, "targets_found", "oops"), "row 3, column targets_found"),
    ],
)
def test_corrupt_run_folder_raises_naming_the_folder(tmp_path: Path, damage, problem: str) -> None:
    run_dir = make_run(tmp_path, "qmix", 4, 1)
    damage(run_dir)
    with pytest.raises(CorruptRunError, match="corrupt run folder") as caught:
        build_report(tmp_path)
    assert caught.value.run_dir == run_dir
    assert str(run_dir) in str(caught.value)
    assert problem in str(caught.value)


def _edit_summary(run_dir: Path, edit) -> None:
    summary = json.loads((run_dir / "summary.json").read_text())
    edit(summary)
    (run_dir / "summary.json").write_text(json.dumps(summary))


def _corrupt_eval_value(run_dir: Path, column: str, value: str) -> None:
    curve = pd.read_csv(run_dir / "eval.csv").astype({column: object})
    curve.loc[2, column] = value
    curve.to_csv(run_dir / "eval.csv", index=False)


def _drop_eval_column(run_dir: Path, column: str) -> None:
    curve = pd.read_csv(run_dir / "eval.csv").drop(columns=[column])
    curve.to_csv(run_dir / "eval.csv", index=False)


def test_cli_exits_2_on_a_corrupt_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_dir = make_run(tmp_path, "random", 3, 0)
    (run_dir / "summary.json").write_text("[]")
    assert main([str(tmp_path)]) == 2
    assert f"error: corrupt run folder {run_dir}" in capsys.readouterr().err


def test_module_entry_point_exits_2_on_an_empty_sweep(tmp_path: Path) -> None:
    """`python -m benchmarks.report` carries main()'s status to the shell: it once
    printed the error and exited 0, so a CI step never saw the report fail."""
    command = [sys.executable, "-m", "benchmarks.report", str(tmp_path)]
    finished = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert finished.returncode == 2, finished.stderr
    assert f"error: no finished runs under {tmp_path}" in finished.stderr


def test_cli_prints_the_markdown_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    curve = learning_curve(14.0, 0)
    curve.loc[curve.index[-5:], "targets_found"] = [13.0, 13.5, 14.0, 14.5, 14.0]
    make_run(tmp_path, "podqn", 4, 0, curve=curve)
    out = tmp_path / "report"
    argv = [str(tmp_path), "--out", str(out), "--algos", "podqn", "--n-uavs", "4"]
    assert main([*argv, "--reps", str(REPS)]) == 0
    stdout = capsys.readouterr().out
    assert "### paper: 4 UAVs" in stdout
    # Score: the last 5 evaluations' mean (13.8); final: 14.0, beside the paper's 14.9.
    assert "| PODQN | — | **13.80 ± n/a [13.80, 13.80]** | 14.00 ± n/a [14.00, 14.00] | 14.9 |" in (
        stdout
    )
    assert "## Aggregates over scenarios and UAV counts (rliable)" in stdout
    assert {p.name for p in out.iterdir()} == {
        "results.csv",
        "table4.csv",
        "table4.md",
        "summary.md",
        "aggregate.csv",
        "aggregate.md",
        "fig9_paper.png",
        "fig10_paper.png",
        "marl_eval.json",
        "missing.txt",
        "score_vs_compute.csv",
        "score_vs_compute.md",
        "score_vs_compute_paper.png",
    }  # no random or reference runs: no normalised score, so no rliable figures


def test_figures_are_written_with_the_expected_size(full_report: Path) -> None:
    for name, (width_in, height_in) in (
        ("fig9_paper.png", plots.FIG9_SIZE_IN),
        ("fig10_paper.png", plots.FIG10_SIZE_IN),
    ):
        path = full_report / name
        assert path.stat().st_size > 50_000
        assert png_size(path) == (round(width_in * plots.DPI), round(height_in * plots.DPI))


def test_legend_title_and_caption_stay_inside_a_figure_of_any_width() -> None:
    """A fixed-size PNG clips what sticks out: ten labels and a long title wrap into rows
    and lines, fewer columns on a one-panel figure than on a wide one."""
    columns, wrapped = {}, {}
    for width_in in (5.6, 11.0):
        figure = Figure(figsize=(width_in, 4.4), layout="constrained")
        axes = figure.subplots()
        handles = [axes.plot([0, 1], [i, i], label=a)[0] for i, a in enumerate(ALGORITHMS)]
        title = "Sample efficiency: budget default, run score = mean of the last 5 evaluations"
        legend = plots.figure_legend(figure, handles, title, fontsize=10, max_columns=10)
        plots.caption(figure, "IQM over runs and UAV counts of each evaluation's score. " * 3)
        renderer = figure.canvas.get_renderer()
        for artist in (legend, figure._supxlabel):
            extent = artist.get_window_extent(renderer)
            assert extent.x0 >= 0 and extent.x1 <= figure.bbox.width, (width_in, artist)
        columns[width_in] = legend._ncols
        wrapped[width_in] = "\n" in legend.get_title().get_text()
    assert 1 < columns[5.6] < columns[11.0] < len(ALGORITHMS)
    assert wrapped == {5.6: True, 11.0: False}


def test_rerunning_overwrites_cleanly(tmp_path: Path) -> None:
    make_run(tmp_path, "podqn", 3, 0, final_targets=10.0)
    make_run(tmp_path, "podqn", 3, 1, final_targets=12.0)
    build_report(tmp_path, algos=["podqn"], n_uavs=[3], reps=REPS)
    first = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    build_report(tmp_path, algos=["podqn"], n_uavs=[3], reps=REPS)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == first
    make_run(tmp_path, "podqn", 3, 1, final_targets=14.0)
    build_report(tmp_path, algos=["podqn"], n_uavs=[3], reps=REPS)
    table = pd.read_csv(tmp_path / "table4.csv")
    assert table_cell(table, 3, "targets_found", "mean", "podqn") == pytest.approx(12.0)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_curves_align_on_shared_frames_without_extrapolating() -> None:
    a = learning_curve(10.0, 0, frames=(0, 1000, 2000, 3000))
    b = learning_curve(12.0, 1, frames=(0, 1500, 2500))
    band = plots.aggregate_curves([a, b], "targets_found")
    assert band is not None
    assert band.frames.tolist() == [0, 1000, 1500, 2000, 2500]
    expected = (np.interp(1500, a["frames"], a["targets_found"]) + b["targets_found"].iloc[1]) / 2
    assert band.mean[2] == pytest.approx(expected)
    assert band.band == "minmax"
    assert (band.low <= band.mean).all() and (band.mean <= band.high).all()


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-2000, 2000, allow_nan=False), min_size=1, max_size=12))
def test_cell_statistics_stay_within_the_data(values: list[float]) -> None:
    (cell,) = statistics.cell_statistics(np.array(values), REPS)
    low, high = min(values), max(values)
    tolerance = 1e-9 * (1 + abs(low) + abs(high))
    assert low - tolerance <= cell["ci_low"] <= cell["ci_high"] <= high + tolerance
    assert low - tolerance <= cell["iqm"] <= high + tolerance
    assert cell["n_seeds"] == len(values)


def test_scenarios_share_one_sweep_and_one_table(tmp_path: Path) -> None:
    for scenario, offset in (("paper", 0.0), ("search", 2.0)):
        for seed in (0, 1):
            make_run(tmp_path, "dqn", 3, seed, final_targets=8 + offset, scenario=scenario)
    result = build_report(tmp_path, algos=["dqn"], n_uavs=[3], reps=REPS)
    table = pd.read_csv(tmp_path / "table4.csv")
    assert sorted(set(table["scenario"])) == ["paper", "search"]
    assert table_cell(table, 3, "targets_found", "mean", "dqn", "search") == 10.0
    assert table_cell(table, 3, "targets_found", "mean", "dqn", "paper") == 8.0
    # The paper's numbers stand beside the paper scenario only.
    assert table_cell(table, 3, "targets_found", "paper", "dqn", "paper") == 5.9
    assert np.isnan(table_cell(table, 3, "targets_found", "paper", "dqn", "search"))
    # The paper's numbers are final evaluations: they stand beside those only.
    assert np.isnan(table_cell(table, 3, "targets_found", "paper", "dqn", evaluation="last"))
    assert "### paper: 3 UAVs" in result.markdown and "### search: 3 UAVs" in result.markdown
    assert {"fig9_paper.png", "fig9_search.png"} <= {p.name for p in tmp_path.iterdir()}


def test_normalised_score_uses_random_and_the_best_reference_of_the_same_cell(
    tmp_path: Path,
) -> None:
    finals = {"random": (6.0, 8.0), "keep_yaw": (9.0, 9.0), "prior_seek": (15.0, 13.0)}
    finals |= {"dqn": (12.0, 8.0)}
    for algo, (seed0, seed1) in finals.items():
        make_run(tmp_path, algo, 3, 0, final_targets=seed0, scenario="search")
        make_run(tmp_path, algo, 3, 1, final_targets=seed1, scenario="search")
    build_report(tmp_path, algos=list(finals), n_uavs=[3], reps=REPS)
    results = pd.read_csv(tmp_path / "results.csv").set_index(["algo", "seed"])
    # random's mean is 7, the best reference (prior_seek) has mean 14: a span of 7.
    assert results.loc[("dqn", 0), "final_normalised_score"] == pytest.approx((12 - 7) / 7)
    assert results.loc[("dqn", 1), "final_normalised_score"] == pytest.approx((8 - 7) / 7)
    assert results.loc[("prior_seek", 1), "final_normalised_score"] == pytest.approx(6 / 7)
    table = pd.read_csv(tmp_path / "table4.csv")
    mean = table_cell(table, 3, "normalised_score", "mean", "dqn", "search")
    assert mean == pytest.approx(((12 - 7) + (8 - 7)) / 2 / 7)
    assert table_cell(table, 3, "normalised_score", "mean", "prior_seek", "search") == 1.0


def test_normalised_score_is_empty_without_random_or_a_reference(tmp_path: Path) -> None:
    make_run(tmp_path, "dqn", 3, 0, final_targets=12.0)
    make_run(tmp_path, "random", 3, 0, final_targets=7.0)
    build_report(tmp_path, algos=["dqn", "random"], n_uavs=[3], reps=REPS)
    results = pd.read_csv(tmp_path / "results.csv")
    for evaluation in ("last", "final", "best"):
        assert results[f"{evaluation}_normalised_score"].isna().all()


def test_a_cell_mixing_configs_is_refused_naming_both_folders(tmp_path: Path) -> None:
    first = make_run(tmp_path, "dqn", 3, 0, algo_config={"lr": 1e-3})
    second = make_run(tmp_path, "dqn", 3, 1, algo_config={"lr": 1e-4})
    with pytest.raises(report.ReportError, match="mixes configs") as caught:
        build_report(tmp_path, algos=["dqn"], n_uavs=[3])
    assert str(first) in str(caught.value) and str(second) in str(caught.value)


def test_variant_labels_are_their_own_rows(tmp_path: Path) -> None:
    make_run(tmp_path, "dqn", 3, 0, final_targets=9.0)
    make_run(tmp_path, "dqn@algo.lr=0.001", 3, 0, final_targets=11.0)
    result = build_report(tmp_path, n_uavs=[3], reps=REPS)
    table = pd.read_csv(tmp_path / "table4.csv")
    assert table_cell(table, 3, "targets_found", "mean", "dqn@algo.lr=0.001") == 11.0
    assert table_cell(table, 3, "targets_found", "mean", "dqn") == 9.0
    assert "| DQN [lr=0.001] |" in result.markdown


def test_a_metric_that_a_run_predates_reads_as_nan(tmp_path: Path) -> None:
    run_dir = make_run(tmp_path, "dqn", 3, 0, final_targets=9.0)
    _drop_eval_column(run_dir, "episode_length")
    _edit_summary(run_dir, lambda s: [s[g].pop("episode_length") for g in ("final", "best")])
    build_report(tmp_path, algos=["dqn"], n_uavs=[3], reps=REPS)
    results = pd.read_csv(tmp_path / "results.csv")
    assert np.isnan(results["final_episode_length"].item())
    assert np.isnan(results["last_episode_length"].item())
    table = pd.read_csv(tmp_path / "table4.csv")
    assert table_cell(table, 3, "episode_length", "n_seeds", "dqn", evaluation="last") == 0
    assert results["final_targets_found"].item() == 9.0


def test_summary_marks_learners_whose_ci_excludes_randoms_mean(tmp_path: Path) -> None:
    """summary.md: a row per algorithm, a column per UAV count; ↑ / ↓ only where a
    learner's whole CI lies above / below random's mean, nothing where it overlaps or
    where a single seed gives no CI."""

    def flat(value: float, seed: int) -> pd.DataFrame:
        curve = learning_curve(value, seed)
        curve["targets_found"] = value + 0.2 * seed  # every evaluation the same per seed
        return curve

    levels = {"random": 7.0, "dqn": 13.0, "vdn": 6.9, "qmix": 2.0, "prior_seek": 15.0}
    for algo, value in levels.items():
        for seed in range(4):
            make_run(tmp_path, algo, 3, seed, curve=flat(value, seed), scenario="search")
    make_run(tmp_path, "podqn", 3, 0, curve=flat(14.0, 0), scenario="search")  # one seed
    build_report(tmp_path, algos=[*levels, "podqn"], n_uavs=[3, 4], reps=REPS)
    text = (tmp_path / "summary.md").read_text()
    targets = text.split("**Targets found")[1].split("**Normalised")[0]
    rows = {
        line.split(" | ")[0][2:]: line for line in targets.splitlines() if line.startswith("| ")
    }
    assert "13.30 [" in rows["DQN"] and rows["DQN"].count("↑") == 1
    assert "↓" in rows["QMIX"] and "↑" not in rows["QMIX"]
    assert "↑" not in rows["VDN"] and "↓" not in rows["VDN"]  # overlaps random's mean
    assert "↑" not in rows["PODQN"] and rows["PODQN"].endswith("| 1 |")
    assert "↑" not in rows["Random"] and "↑" not in rows["Prior seek (ref.)"]  # not learners
    assert "4 UAVs" not in text  # no runs there: no column
    assert text.count("| Algorithm |") == 4  # targets, normalised score, reward, success


def test_summary_seed_counts_name_their_uav_counts(tmp_path: Path) -> None:
    """With two UAV counts the seed column says which count each number is for: a
    learner with no runs at 5 UAVs and 3 at 3 reads "0 / 3" under "Seeds (5 / 3 UAVs)"."""
    for seed in range(3):
        make_run(tmp_path, "random", 3, seed, final_targets=7.0 + seed, scenario="search")
        make_run(tmp_path, "random", 5, seed, final_targets=8.0 + seed, scenario="search")
        make_run(tmp_path, "dqn", 3, seed, final_targets=9.0 + seed, scenario="search")
    build_report(tmp_path, algos=["random", "dqn"], n_uavs=[5, 3], reps=REPS)
    targets = (tmp_path / "summary.md").read_text().split("**Targets found")[1]
    header = next(line for line in targets.splitlines() if line.startswith("| Algorithm"))
    assert header == "| Algorithm | 5 UAVs | 3 UAVs | Seeds (5 / 3 UAVs) |"
    rows = {
        line.split(" | ")[0][2:]: line for line in targets.splitlines() if line.startswith("| ")
    }
    assert rows["DQN"].endswith("| 0 / 3 |") and rows["Random"].endswith("| 3 / 3 |")


def test_summary_titles_count_each_scenarios_targets_from_its_runs_files(tmp_path: Path) -> None:
    """'of N' is read from the targets file each run's config.yaml names: 15 for Table 3,
    45 for `large`'s file; none where a file is gone. (A scenario whose runs name
    different files is refused: `test_a_scenario_whose_cells_differ_in_env_is_refused`.)"""
    files = {"paper": None, "large": None, "gone": "nowhere.csv"}
    for scenario, targets_file in files.items():
        env = {"width": 100.0, "height": 100.0, "targets_file": targets_file}
        for seed in range(2):
            make_run(tmp_path, "dqn", 3, seed, final_targets=9.0 + seed, scenario=scenario,
                     env=env if targets_file else None)  # fmt: skip
    build_report(tmp_path, algos=["dqn"], n_uavs=[3], reps=REPS)
    text = (tmp_path / "summary.md").read_text()
    sections = dict(part.split("\n", 1) for part in text.split("\n## ")[1:])
    assert "**Targets found (of 15)**" in sections["paper"]
    assert "**Success rate (all 15 found)**" in sections["paper"]
    assert "**Targets found (of 45)**" in sections["large"]
    assert "**Success rate (all 45 found)**" in sections["large"]
    assert "**Targets found**" in sections["gone"]
    assert "**Success rate (all found)**" in sections["gone"]


def test_summary_leaves_out_a_metric_the_sweep_cannot_define(tmp_path: Path) -> None:
    """Without random and a reference the normalised score is undefined: no empty table."""
    for seed in range(2):
        make_run(tmp_path, "dqn", 3, seed, final_targets=9.0 + seed, scenario="search")
    build_report(tmp_path, algos=["dqn"], n_uavs=[3], reps=REPS)
    text = (tmp_path / "summary.md").read_text()
    assert "**Targets found" in text and "**Normalised" not in text
    assert text.count("| DQN |") == 3  # targets, reward, success


@pytest.mark.parametrize(
    ("algo", "low", "high", "mark"),
    [
        ("podqn", 9.0, 11.0, " ↑"),
        ("podqn@algo.front_end=linear", 9.0, 11.0, " ↑"),  # a variant is its learner's
        ("dqn@hparams=paper", 5.0, 7.5, " ↓"),
        ("dqn", 7.0, 9.0, ""),  # the CI holds random's mean
        ("lawnmower", 9.0, 11.0, ""),  # references are not marked
    ],
)
def test_a_learner_or_its_variant_is_marked_against_random(algo, low, high, mark):
    from benchmarks.report.summary_table import versus_random

    def cell(seeds: int) -> pd.Series:
        return pd.Series({"ci_low": low, "ci_high": high, "n_seeds": seeds})

    assert versus_random(algo, cell(3), random_mean=8.0) == mark
    assert versus_random(algo, cell(1), random_mean=8.0) == ""  # one seed: no CI


def test_algos_labels_keep_a_variants_comma_joined_overrides() -> None:
    # A variant's folder joins its overrides with commas; the list's own commas split labels.
    tokens = ["dqn,podqn@algo.front_end=linear,algo.recurrent=false", "random", "vdn,qmix"]
    assert cli._split_labels(tokens) == [
        "dqn",
        "podqn@algo.front_end=linear,algo.recurrent=false",
        "random",
        "vdn",
        "qmix",
    ]
    assert cli._split_labels(None) is None


def test_a_variant_label_without_runs_is_refused_by_name(tmp_path: Path) -> None:
    make_run(tmp_path, "dqn", 3, 0, final_targets=12.0)
    with pytest.raises(report.ReportError, match=r"no finished run of \['dqn@algo.lr=0.5'\]"):
        build_report(tmp_path, algos=["dqn", "dqn@algo.lr=0.5"], n_uavs=[3], reps=REPS)


def test_summary_leads_with_the_absolute_metric_and_says_which_runs_lack_it(tmp_path: Path):
    """Where runs measured the absolute metric, summary.md's first table is it (SPEC §10);
    a row whose runs predate it says 'not measured', one with some runs says how many,
    and the marks compare with random's absolute mean."""
    absolute = {"random": 6.0, "dqn": 12.0}
    for algo, value in (("random", 7.0), ("dqn", 13.0), ("vdn", 11.0)):
        for seed in range(3):
            run = make_run(tmp_path, algo, 3, seed, final_targets=value, scenario="unknown")
            if algo in absolute and not (algo == "dqn" and seed == 2):
                summary = json.loads((run / "summary.json").read_text())
                summary["absolute"] = {"episodes": 200, "targets_found": absolute[algo] + seed}
                (run / "summary.json").write_text(json.dumps(summary))
    build_report(tmp_path, algos=["random", "dqn", "vdn"], n_uavs=[3], reps=REPS)
    text = (tmp_path / "summary.md").read_text()
    first = text.split("\n**")[1]
    assert first.startswith("Targets found (of 15) on fresh episodes (absolute metric")
    rows = {line.split(" | ")[0][2:]: line for line in first.splitlines() if line.startswith("| ")}
    assert rows["VDN"] == "| VDN | not measured | 0 of 3 |"
    assert "12.50 [" in rows["DQN"] and "(2 of 3 runs)" in rows["DQN"] and "↑" in rows["DQN"]
    assert "7.00 [" in rows["Random"] and rows["Random"].endswith("| 3 |")
    assert "**Targets found (of 15)**" in text  # the last-5 score stays beside it


def test_score_against_compute_lists_each_learners_cpu_seconds_and_draws_them(tmp_path: Path):
    """score_vs_compute.md / .csv: per cell, the median over seeds of a seed's final
    wall_time_s (its CPU-seconds) beside its score; learners only in the table, the
    non-learners drawn as lines in the figure."""
    for seed in range(3):
        make_run(tmp_path, "random", 3, seed, final_targets=7.0, scenario="search")
        curve = learning_curve(12.0, seed)
        curve["wall_time_s"] = curve["frames"] / 100 * (seed + 1)  # 3 seeds: 1x, 2x, 3x
        make_run(tmp_path, "dqn", 3, seed, curve=curve, scenario="search")
    build_report(tmp_path, algos=["random", "dqn"], n_uavs=[3], reps=REPS)
    frame = pd.read_csv(tmp_path / "score_vs_compute.csv")
    dqn = frame[frame.algo == "dqn"].iloc[0]
    last_frame = float(curve["frames"].iloc[-1])
    assert dqn["cpu_s_per_seed"] == pytest.approx(last_frame / 100 * 2, abs=0.1)  # the median
    assert dqn["seeds"] == 3 and dqn["last_score"] > 7
    text = (tmp_path / "score_vs_compute.md").read_text()
    assert "| DQN | smoke |" in text and "| Random |" not in text
    assert (tmp_path / "score_vs_compute_search.png").stat().st_size > 10_000
