"""The training-throughput benchmark's quick mode runs and writes a well-formed CSV."""

from __future__ import annotations

import csv
import math

from benchmarks import train_throughput


def test_quick_mode_writes_positive_rates(tmp_path):
    out = tmp_path / "bench" / "train_throughput.csv"
    returned = train_throughput.main(["--quick", "--out", str(out)])
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == train_throughput.CSV_COLUMNS
    assert [(row["algo"], row["n_uavs"]) for row in rows] == [("dqn", "3"), ("podqn", "3")]
    assert len(returned) == len(rows)
    for row in rows:
        assert int(row["updates_timed"]) == 2 and int(row["batches_timed"]) == 1
        for key in ("frames_per_s", "updates_per_s", "s_per_1k_episodes"):
            value = float(row[key])
            assert math.isfinite(value) and value > 0, (row["algo"], key, value)
        collect, update = (
            float(row["collect_s_per_1k_episodes"]),
            float(row["update_s_per_1k_episodes"]),
        )
        assert math.isclose(float(row["s_per_1k_episodes"]), collect + update, abs_tol=0.02)


def test_random_has_no_update_rate_and_only_collection_time(tmp_path):
    out = tmp_path / "random.csv"
    (row,) = train_throughput.main(["--quick", "--algos", "random", "--out", str(out)])
    assert row["frames_per_s"] > 0 and math.isnan(row["updates_per_s"])
    assert row["update_s_per_1k_episodes"] == 0 and row["s_per_1k_episodes"] > 0
    assert "nan" in out.read_text()
