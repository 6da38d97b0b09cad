"""`make bench-scale` (issue 25): its points, its fits and its figure, on tiny sizes."""

from __future__ import annotations

import math

import pytest

from benchmarks.perf import scale_costs


def test_the_exponent_is_the_log_log_slope():
    xs = [3, 10, 30, 100]
    assert scale_costs.exponent(xs, [5 * x**2 for x in xs]) == pytest.approx(2.0)
    assert scale_costs.exponent(xs, [7.0] * 4) == pytest.approx(0.0, abs=1e-9)
    assert math.isnan(scale_costs.exponent([3], [1.0]))


def test_the_tail_exponent_shows_a_quadratic_term_the_whole_fit_dilutes():
    rows = [{"n_uavs": n, "cost": 100 + n**2} for n in (3, 5, 10, 20, 50, 100)]
    fitted = scale_costs.fits(rows, "env_vs_n", "cost", "n_uavs")
    assert fitted["points"] == 6
    assert fitted["exponent_all"] < 1.5 < fitted["exponent_tail"] <= 2.0


def test_an_env_point_and_an_update_point_measure_time_and_memory():
    env = scale_costs.env_point(n_uavs=3, num_envs=4, min_time=0.01, seed=0)
    assert env["env_steps_per_s"] == pytest.approx(4e6 / env["us_per_step"], rel=1e-3)
    assert env["peak_mib"] >= env["growth_mib"] >= 0
    update = scale_costs.update_point("dqn", n_uavs=3, n_updates=1, seed=0)
    assert update["ms_per_update"] > 0 and update["peak_mib"] > 0


def test_a_point_runs_in_its_own_process_and_reports_one_json_line():
    point = scale_costs.run_point(
        ["--point", "env", "--n", "4", "--num-envs", "2", "--min-time", "0.01"], threads=1
    )
    assert (point["n_uavs"], point["num_envs"]) == (4, 2) and point["peak_mib"] > 100


def test_the_figure_is_written(tmp_path):
    env_rows = [
        {
            "curve": curve,
            "n_uavs": n,
            "num_envs": b,
            "us_per_step": 10.0 * n,
            "env_steps_per_s": 1e3 * b,
            "growth_mib": 1.0 + n,
        }
        for curve, n, b in (
            ("env_vs_n", 3, 8),
            ("env_vs_n", 5, 8),
            ("env_vs_num_envs", 3, 1),
            ("env_vs_num_envs", 3, 8),
        )
    ]
    updates = [{"algo": "dqn", "n_uavs": n, "ms_per_update": 2.0 * n} for n in (3, 5)]
    scale_costs.plot(env_rows, updates, tmp_path / "scale.png")
    assert (tmp_path / "scale.png").stat().st_size > 10_000
