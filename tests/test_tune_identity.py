"""A study is one experiment (benchmarks/tune_identity.py): a run of another config never
extends it, an exported (committed) study changes only under `--resume`, and a killed
`tune` leaves its sweep the study's lock."""

from __future__ import annotations

import fcntl
import shutil
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
import yaml

from benchmarks import tune
from benchmarks import tune_identity as identity
from tests.conftest import scenario_without_adopted_values

SCRATCH = scenario_without_adopted_values()
COMMITTED = tune.ROOT / "results" / "tuning" / "search"
SMOKE = ["budget=smoke", "budget.total_frames=800"]


def _bytes(folder: Path, name: str) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob(f"{name}[._]*"))}


def _committed_copy(tmp_path: Path) -> Path:
    """results/tuning/ with search's dqn study only: a test that failed would write there."""
    export = tmp_path / "results" / "tuning"
    (export / "search").mkdir(parents=True)
    for path in COMMITTED.glob("dqn[._]*"):
        shutil.copy(path, export / "search" / path.name)
    return export


def test_tune_with_an_override_leaves_a_committed_study_as_it_is(tmp_path, capsys):
    """The issue's command: it restored the committed study, added a smoke-budget trial and
    rewrote its .db, _best.yaml and _trials.csv. Now it is refused before anything runs;
    with `--resume` too, since a smoke trial is another experiment."""
    export = _committed_copy(tmp_path)
    before, committed = _bytes(export / "search", "dqn"), _bytes(COMMITTED, "dqn")
    argv = ["dqn", "--scenario", "search", "--space", "narrow", "--trials", "17", "--jobs", "1"]
    argv += ["--out", str(tmp_path / "x"), "--export", str(export), "budget=smoke"]
    assert tune.main(argv) == 2
    assert "only --resume dqn extends" in capsys.readouterr().err
    assert tune.main([*argv, "--resume", "dqn"]) == 2
    error = capsys.readouterr().err
    assert "budget.total_frames: study 40000, asked 1600" in error and len(error.splitlines()) == 1
    assert tune.main(["--snapshot", *argv]) == 2  # a snapshot would rewrite it too
    assert _bytes(export / "search", "dqn") == before
    assert _bytes(COMMITTED, "dqn") == committed
    assert not (tmp_path / "x").exists()


def _study_of(out: Path, overrides: list[str], space: str = "wide") -> optuna.Study:
    """A study recorded as a sweep of `overrides` records it, with one trial."""
    wanted = identity.trial_identity("dqn", SCRATCH, space, overrides)
    out.mkdir(parents=True, exist_ok=True)
    tune._record(out, "dqn", space, 4, wanted)
    study = tune.load_study(out, "dqn")
    lr = optuna.distributions.LogUniformDistribution(1e-4, 5e-3)
    study.tell(study.ask({"algo.lr": lr}), 9.0)
    return study


@pytest.mark.parametrize(
    ("changed", "key"),
    [
        (["budget.total_frames=1600"], "budget.total_frames: study 800, asked 1600"),
        (["env.sensor_range=7"], "env.sensor_range"),
        (["seeds=[100,102]"], "seeds: study [100, 101], asked [100, 102]"),
        (["seed=7"], "seed: study 100, asked 7"),
        (["tune_space=narrow"], "space.name: study 'wide', asked 'narrow'"),
    ],
)
def test_a_study_of_another_config_is_refused_naming_the_keys(tmp_path, capsys, changed, key):
    """Any result key of the trial config but the searched ones is the study's identity,
    not only `algo.*`: an unexported study under --out is not extended by another one."""
    out = tmp_path / "runs"
    _study_of(out / SCRATCH, SMOKE)
    argv = ["dqn", "--scenario", SCRATCH, "--trials", "4", "--out", str(out)]
    argv += ["--export", str(tmp_path / "export")]
    space = [f"--space={changed[0].split('=')[1]}"] if changed[0].startswith("tune_space") else []
    overrides = [] if space else changed
    assert tune.main([*argv, *space, *SMOKE, *overrides]) == 2
    error = capsys.readouterr().err
    assert key in error and error.startswith("error: ") and len(error.splitlines()) == 1
    assert tune.finished_trials(out / SCRATCH, "dqn") == 1


def test_a_resume_names_this_study_and_a_study_that_exists(tmp_path, capsys):
    out, export = tmp_path / "runs", tmp_path / "export"
    argv = ["dqn", "--scenario", SCRATCH, "--out", str(out), "--export", str(export), *SMOKE]
    assert tune.main([*argv, "--resume", "dqn"]) == 2
    assert "no study dqn under" in capsys.readouterr().err
    _study_of(export / SCRATCH, SMOKE)
    assert tune.main([*argv, "--resume", "vdn"]) == 2
    assert "(--resume dqn)" in capsys.readouterr().err


def test_a_committed_study_without_a_recorded_identity_is_the_default_protocol():
    """The committed studies predate the record: they are what `make tune` composed, no
    override but the name's fixed `algo.*` ones, in their recorded space."""
    study = tune.load_study(COMMITTED, "dqn")
    assert identity.IDENTITY not in study.user_attrs
    derived = identity.study_identity(study, "search")
    assert derived == identity.trial_identity("dqn", "search", "narrow", [])
    assert derived["budget.total_frames"] == 40000 and derived["seeds"] == [100, 101]
    assert identity.fixed_overrides("podqn@front_end=linear") == ["algo.front_end=linear"]


def _trial_folder_exists(out: Path) -> bool:
    return any(out.glob(f"{SCRATCH}/smoke*/**/config.yaml"))


def _states(db: Path) -> list[str]:
    with sqlite3.connect(db) as connection:
        return [row[0] for row in connection.execute("SELECT state FROM trials ORDER BY number")]


def _wait(condition, what: str, process: subprocess.Popen | None = None) -> None:
    """Poll `condition` (a handshake, not a timing assumption) for up to 5 minutes."""
    deadline = time.monotonic() + 300
    while not condition():
        if process is not None and process.poll() is not None:
            pytest.fail(f"tune exited with {process.returncode} before {what}")
        if time.monotonic() > deadline:
            pytest.fail(f"no {what} after 5 minutes")
        time.sleep(0.2)


def _lock_free(out: Path) -> bool:
    with open(out / f"{SCRATCH}" / "dqn.lock", "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        fcntl.flock(handle, fcntl.LOCK_UN)
        return True


@pytest.mark.xdist_group("sweep")
def test_a_killed_tune_leaves_its_sweep_the_lock_and_the_sweep_records_its_trial(tmp_path):
    """`kill -9` of the tune parent (as `timeout -s KILL` does) freed the study lock while
    its sweep trained on: the rerun took the live trial for a dead one and retried it, and
    the orphan's tell() raised (1 complete, 1 failed, 1 interrupted). The sweep holds the
    lock now: the rerun is refused while it lives, and its trial is recorded COMPLETE."""
    out, export = tmp_path / "tuning", tmp_path / "export"
    argv = ["dqn", "--jobs", "1", "--out", str(out), "--export", str(export), "--trials", "1"]
    argv += ["--scenario", SCRATCH, "--space", "narrow", "budget=smoke"]
    parent = subprocess.Popen(
        [sys.executable, "-m", "benchmarks.tune", *argv], cwd=tune.ROOT,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        _wait(lambda: _trial_folder_exists(out), "trial folder", parent)
        children = Path(f"/proc/{parent.pid}/task/{parent.pid}/children").read_text().split()
        (sweep,) = map(int, children)
        # Stopped, the sweep cannot finish its trial before the rerun: a live orphan.
        subprocess.run(["kill", "-STOP", str(sweep)], check=True)
    finally:
        parent.kill()
        parent.wait()
    try:
        assert _states(out / SCRATCH / "dqn.db") == ["RUNNING"]
        with pytest.raises(SystemExit, match="the sweep of a killed one"):
            tune.main(argv)
        assert _states(out / SCRATCH / "dqn.db") == ["RUNNING"]  # nothing requeued
    finally:
        subprocess.run(["kill", "-CONT", str(sweep)], check=True)
    _wait(lambda: _lock_free(out), "free lock (the sweep's exit)")
    assert _states(out / SCRATCH / "dqn.db") == ["COMPLETE"]
    assert tune.main(argv) == 0  # nothing left to run; exports the orphan's trial
    best = yaml.safe_load((export / SCRATCH / "dqn_best.yaml").read_text())
    assert (best["trials_complete"], best["trials_failed"], best["trials_interrupted"]) == (1, 0, 0)


def test_a_confirmation_of_another_config_leaves_a_committed_verdict_as_it_is(tmp_path, capsys):
    """`confirm` with `budget=smoke` restored the committed study, trained its candidates
    at the smoke budget and wrote that verdict over the committed one."""
    from benchmarks import confirm

    export = tmp_path / "results" / "tuning"
    (export / "unknown").mkdir(parents=True)
    for path in (tune.ROOT / "results" / "tuning" / "unknown").glob("dqn[._]*"):
        shutil.copy(path, export / "unknown" / path.name)
    before = _bytes(export / "unknown", "dqn")
    argv = ["dqn", "--scenario", "unknown", "--top", "1", "--out", str(tmp_path / "runs")]
    assert confirm.main([*argv, "--export", str(export), *SMOKE]) == 2
    error = capsys.readouterr().err
    assert "budget.total_frames: study 40000, asked 800" in error and len(error.splitlines()) == 1
    assert _bytes(export / "unknown", "dqn") == before
    assert not (tmp_path / "runs" / "unknown" / "confirm").exists()


def test_an_override_that_does_not_compose_is_one_line_before_any_study(tmp_path, capsys):
    argv = ["dqn", "--scenario", SCRATCH, "--out", str(tmp_path / "runs")]
    assert tune.main([*argv, "--export", str(tmp_path / "export"), "algo.lrr=0.1"]) == 2
    error = capsys.readouterr().err
    assert "Could not override 'algo.lrr'" in error and len(error.splitlines()) == 1
    assert not (tmp_path / "runs").exists()
