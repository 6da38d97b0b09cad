"""A sweep through Hydra's submitit_local launcher (the Slurm code path, run locally)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_sweep(out_dir: Path, *extra: str) -> subprocess.CompletedProcess:
    command = [
        sys.executable, "-m", "benchmarks.train", "-m",
        "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=5",
        "algo=random,dqn", "budget=smoke", f"out_dir={out_dir}", "threads=1", "progress=false",
        *extra,
    ]  # fmt: skip
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=240)


@pytest.mark.xdist_group("sweep")
def test_submitit_local_runs_two_cells_and_a_rerun_keeps_them(tmp_path):
    result = run_sweep(tmp_path)
    assert result.returncode == 0, result.stderr[-2000:]
    summaries = sorted(tmp_path.glob("smoke/paper/*/n3/seed0/summary.json"))
    assert [p.parts[-4] for p in summaries] == ["dqn", "random"]
    for path in summaries:
        assert json.loads(path.read_text())["status"] == "finished"
    stamps = {p: p.stat().st_mtime_ns for p in summaries}

    rerun = run_sweep(tmp_path)  # a re-launched sweep skips finished cells
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert {p: p.stat().st_mtime_ns for p in summaries} == stamps

    report = subprocess.run(
        [sys.executable, "-m", "benchmarks.report", str(tmp_path / "smoke"),
         "--algos", "random", "dqn", "--n-uavs", "3"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert report.returncode == 0, report.stderr[-2000:]
    results = pd.read_csv(tmp_path / "smoke" / "results.csv")
    assert sorted(results["algo"]) == ["dqn", "random"]
