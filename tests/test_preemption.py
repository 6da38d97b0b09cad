"""Preemption: SIGUSR2 / SIGTERM checkpoint at the next batch boundary, stop, resume exactly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch

import algos.training.cell as cell_module
import algos.training.trainer as trainer
from algos.training.preemption import Preempted, PreemptionGuard, preemption_signals
from tests.conftest import compose_config
from tests.test_train import metrics_only, read_csv

ROOT = Path(__file__).resolve().parents[1]
# An unhandled SIGUSR2 would kill the test process: only run where handlers can be set.
pytestmark = pytest.mark.skipif(
    threading.current_thread() is not threading.main_thread(),
    reason="signal handlers can only be installed from the main thread",
)


class Recorder:
    """A stand-in for a launcher's own handler (submitit's requeue)."""

    def __init__(self):
        self.calls: list[int] = []

    def __call__(self, signum, frame):
        self.calls.append(signum)


@pytest.fixture
def recorders():
    """Previous handlers for SIGUSR2 and SIGTERM, put back after the test."""
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGUSR2, signal.SIGTERM)}
    installed = {sig: Recorder() for sig in saved}
    for sig, handler in installed.items():
        signal.signal(sig, handler)
    yield installed
    for sig, handler in saved.items():
        signal.signal(sig, handler)


def test_guard_flags_the_signal_then_hands_it_to_the_previous_handler(recorders):
    usr2 = recorders[signal.SIGUSR2]
    with pytest.raises(Preempted, match="SIGUSR2 received: saved"), PreemptionGuard() as guard:
        assert signal.getsignal(signal.SIGUSR2) == guard._handle
        os.kill(os.getpid(), signal.SIGUSR2)
        assert guard.requested and usr2.calls == []  # only a flag until a batch boundary
        guard.stop("saved")
    assert usr2.calls == [signal.SIGUSR2]  # e.g. submitit's checkpoint-and-requeue
    assert {sig: signal.getsignal(sig) for sig in recorders} == recorders


def test_a_signal_after_the_last_check_is_raised_again_on_exit(recorders):
    with PreemptionGuard():
        os.kill(os.getpid(), signal.SIGTERM)
    assert recorders[signal.SIGTERM].calls == [signal.SIGTERM]
    assert recorders[signal.SIGUSR2].calls == []


def test_train_installs_its_handlers_only_while_it_runs(recorders, tmp_path, monkeypatch):
    seen = []
    real_evaluate = cell_module.evaluate

    def record_handlers(*args, **kwargs):
        seen.append({sig: signal.getsignal(sig) for sig in recorders})
        return real_evaluate(*args, **kwargs)

    monkeypatch.setattr(cell_module, "evaluate", record_handlers)
    trainer.train(compose_config("algo=dqn", "budget=smoke"), tmp_path / "done")
    assert seen and all(during[sig] is not recorders[sig] for during in seen for sig in during)
    assert {sig: signal.getsignal(sig) for sig in recorders} == recorders
    with pytest.raises(ValueError):  # a failing run restores them too
        trainer.train(compose_config("algo=dqn", "budget=smoke", "env.obs=x"), tmp_path / "bad")
    assert {sig: signal.getsignal(sig) for sig in recorders} == recorders


def test_preempted_run_in_process_resumes_to_the_uninterrupted_result(tmp_path, monkeypatch):
    """The signal lands mid-run (frame 1200: no periodic checkpoint there); the run saves
    at that batch boundary, stops, and the rerun ends exactly where the reference does.
    Two updates per episode, not PODQN's 8: any count resumes alike, in a third the time."""
    overrides = ["algo=podqn", "budget=smoke", "budget.total_frames=2400",
                 "budget.eval_every=400", "budget.checkpoint_every=800",
                 "algo.updates_per_episode=2"]  # fmt: skip
    reference = trainer.train(compose_config(*overrides), tmp_path / "reference")
    before = signal.getsignal(signal.SIGUSR2)
    real_evaluate = cell_module.evaluate
    calls = {"n": 0}

    def signal_at_frame_1200(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:  # evaluations at 0, 400, 800, 1200
            os.kill(os.getpid(), signal.SIGUSR2)
        return real_evaluate(*args, **kwargs)

    monkeypatch.setattr(cell_module, "evaluate", signal_at_frame_1200)
    with pytest.raises(Preempted, match="frame 1200"):
        trainer.train(compose_config(*overrides), tmp_path / "resumed")
    assert not (tmp_path / "resumed" / "summary.json").exists()
    assert read_csv(tmp_path / "resumed" / "eval.csv")[-1]["frames"] == "1200"
    assert signal.getsignal(signal.SIGUSR2) is before
    monkeypatch.setattr(cell_module, "evaluate", real_evaluate)
    resumed = trainer.train(compose_config(*overrides), tmp_path / "resumed")
    assert resumed["final"] == reference["final"] and resumed["best"] == reference["best"]
    for name in ("eval.csv", "train.csv"):
        ours, theirs = (read_csv(tmp_path / run / name) for run in ("resumed", "reference"))
        drop = ("wall_time_s", "frames_per_s", "updates_per_s")
        assert [{k: v for k, v in r.items() if k not in drop} for r in ours] == [
            {k: v for k, v in r.items() if k not in drop} for r in theirs
        ], name
    ref_state = torch.load(tmp_path / "reference" / "checkpoint.pt", weights_only=True)
    new_state = torch.load(tmp_path / "resumed" / "checkpoint.pt", weights_only=True)
    for key, value in ref_state["loss"].items():
        torch.testing.assert_close(new_state["loss"][key], value, rtol=0, atol=0)


def cli(run_dir: Path) -> list[str]:
    return [
        sys.executable, "-m", "benchmarks.train", "algo=dqn", "budget=smoke",
        "budget.total_frames=3200", "budget.eval_every=800", "budget.checkpoint_every=400",
        "threads=1", "progress=false", f"hydra.run.dir={run_dir}",
    ]  # fmt: skip


def launch_until_checkpoint(command: list[str], run_dir: Path, **popen) -> subprocess.Popen:
    """Start a CLI run; return once its first checkpoint exists (or it ended)."""
    process = subprocess.Popen(command, cwd=ROOT, **popen)
    deadline = time.monotonic() + 240
    while not (run_dir / "checkpoint.pt").exists() and process.poll() is None:
        assert time.monotonic() < deadline, "no checkpoint within 240 s"
        time.sleep(0.01)
    return process


def test_sigusr2_stops_a_cli_run_which_the_same_command_resumes_exactly(tmp_path):
    reference = subprocess.run(cli(tmp_path / "reference"), cwd=ROOT, capture_output=True,
                               text=True, timeout=300)  # fmt: skip
    assert reference.returncode == 0, reference.stderr[-2000:]

    run_dir = tmp_path / "preempted"
    process = launch_until_checkpoint(cli(run_dir), run_dir, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True)  # fmt: skip
    process.send_signal(signal.SIGUSR2)
    _, stderr = process.communicate(timeout=240)
    assert process.returncode != 0, "the run finished before the signal arrived"
    assert "Preempted" in stderr and "SIGUSR2 received" in stderr, stderr[-2000:]
    assert (run_dir / "checkpoint.pt").is_file() and not (run_dir / "summary.json").exists()
    stopped_at = int(read_csv(run_dir / "train.csv")[-1]["frames"])
    assert 400 <= stopped_at < 3200

    again = subprocess.run(cli(run_dir), cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    assert f"[resume] {run_dir} from frame {stopped_at}" in again.stdout
    assert metrics_only(read_csv(run_dir / "eval.csv")) == metrics_only(
        read_csv(tmp_path / "reference" / "eval.csv")
    )
    ours, theirs = (
        json.loads((d / "summary.json").read_text()) for d in (run_dir, tmp_path / "reference")
    )
    for key in ("status", "fingerprint", "frames", "episodes", "updates", "final", "best"):
        assert ours[key] == theirs[key], key


def test_the_preemption_signal_follows_submitits_variable(monkeypatch):
    monkeypatch.delenv("SUBMITIT_PREEMPT_SIGNAL", raising=False)
    assert preemption_signals() == (signal.SIGTERM, signal.SIGUSR2)
    monkeypatch.setenv("SUBMITIT_PREEMPT_SIGNAL", "USR1")
    assert preemption_signals() == (signal.SIGTERM, signal.SIGUSR1)
    monkeypatch.setenv("SUBMITIT_PREEMPT_SIGNAL", "NOPE")
    with pytest.raises(ValueError, match="NOPE"):
        preemption_signals()


# A run whose first evaluation is slow (it waits for the file "go"), in its own process:
# signals must reach a process whose main thread is busy, as a huge config's is.
SLOW_FIRST_EVALUATION = """
import sys, time
from pathlib import Path
import algos.training.cell as cell_module
import algos.training.preemption as preemption
import algos.training.trainer as trainer
from tests.conftest import compose_config

run, flags = Path(sys.argv[1]), Path(sys.argv[2])
real_handle, real_evaluate = preemption.PreemptionGuard._handle, cell_module.evaluate
real_collect, handled = cell_module.Cell.collect, []

def handle(self, signum, frame):
    real_handle(self, signum, frame)
    handled.append(signum)
    (flags / f"handled{len(handled)}").touch()

def slow_evaluate(*args, **kwargs):
    (flags / "evaluating").touch()
    while not (flags / "go").exists():
        time.sleep(0.01)
    return real_evaluate(*args, **kwargs)

def collect(self):
    (flags / "collected").touch()
    return real_collect(self)

preemption.PreemptionGuard._handle = handle
cell_module.evaluate, cell_module.Cell.collect = slow_evaluate, collect
try:
    trainer.train(compose_config("algo=random", "budget=smoke", "threads=1"), run)
except preemption.Preempted as error:
    print(error)
    sys.exit(3)
"""


def start_slow_run(tmp_path: Path) -> tuple[subprocess.Popen, Path, Path]:
    run, flags = tmp_path / "run", tmp_path / "flags"
    flags.mkdir(exist_ok=True)
    command = [sys.executable, "-c", SLOW_FIRST_EVALUATION, str(run), str(flags)]
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)  # fmt: skip
    wait_for(flags / "evaluating", process)
    return process, run, flags


def wait_for(path: Path, process: subprocess.Popen) -> None:
    deadline = time.monotonic() + 240  # a hang guard, not a timing assertion
    while not path.exists():
        assert process.poll() is None, process.communicate()[1][-2000:]
        assert time.monotonic() < deadline, f"no {path.name} within 240 s"
        time.sleep(0.01)


def test_a_signal_during_the_first_evaluation_stops_before_the_first_batch(tmp_path):
    process, run, flags = start_slow_run(tmp_path)
    try:
        process.send_signal(signal.SIGTERM)
        wait_for(flags / "handled1", process)
        (flags / "go").touch()  # the evaluation ends; the run must not go on to a batch
        stdout, stderr = process.communicate(timeout=240)
    finally:
        process.kill()
    assert process.returncode == 3, stderr[-2000:]
    assert "SIGTERM received: stopped before the first batch" in stdout
    assert not (flags / "collected").exists()
    assert not (run / "checkpoint.pt").exists() and not (run / "summary.json").exists()


def test_a_second_signal_stops_a_phase_that_never_ends_and_the_rerun_finishes(tmp_path):
    process, run, flags = start_slow_run(tmp_path)
    try:
        process.send_signal(signal.SIGTERM)
        wait_for(flags / "handled1", process)
        process.send_signal(signal.SIGTERM)  # "go" never comes: only the signal ends it
        stdout, stderr = process.communicate(timeout=240)
    finally:
        process.kill()
    assert process.returncode == 3, stderr[-2000:]
    assert "a second signal stops at once, without a checkpoint" in stdout
    assert not (flags / "collected").exists() and not (run / "checkpoint.pt").exists()
    (flags / "go").touch()  # the same run, unsignalled: the folder (and its lock) are free
    again = subprocess.run([sys.executable, "-c", SLOW_FIRST_EVALUATION, str(run), str(flags)],
                           cwd=ROOT, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert again.returncode == 0, again.stderr[-2000:]
    assert json.loads((run / "summary.json").read_text())["status"] == "finished"
