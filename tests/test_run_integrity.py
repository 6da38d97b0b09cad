"""A result is never silently wrong: crash windows at the final commit, truncated CSVs,
the contents of the files a config names, resource limits, the lock, corrupt files."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

import algos.training.cell as cell_module
import algos.training.trainer as trainer
from algos.training.run_folder import CorruptRunFolder, RunConfigMismatch, RunFolder, RunFolderBusy
from benchmarks.report.build import ReportError, build_report
from benchmarks.report.sweep_runs import CorruptRunError, RunKey, load_run
from conf import run_format
from conf.checks import ConfigValueError
from conf.resources import ResourceError, check_memory, estimate_memory
from envs import ConfigError, EnvConfig, UAVSearchEnv
from tests.conftest import compose_config
from tests.test_preemption import launch_until_checkpoint
from tests.test_report import learning_curve, make_run
from tests.test_train import read_csv

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ("algo=dqn", "budget=smoke", "budget.eval_every=400", "budget.total_frames=1600")
TIMING = ("wall_time_s", "frames_per_s", "updates_per_s")
UNTIMED_SUMMARY = ("wall_time_s", "machine")


def without_timing(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k not in TIMING} for row in rows]


def assert_same_run(ours: Path, reference: Path) -> None:
    """Every file a run is reported from equals the uninterrupted run's (timings aside)."""
    for name in ("eval.csv", "train.csv"):
        assert without_timing(read_csv(ours / name)) == without_timing(
            read_csv(reference / name)
        ), name
    mine, theirs = (json.loads((d / "summary.json").read_text()) for d in (ours, reference))
    for key in UNTIMED_SUMMARY:
        mine.pop(key), theirs.pop(key)
    assert mine == theirs
    new, old = (torch.load(d / "checkpoint.pt", weights_only=True) for d in (ours, reference))
    for key, value in old["loss"].items():
        torch.testing.assert_close(new["loss"][key], value, rtol=0, atol=0)
    untimed = [
        [
            {k: v for k, v in row.items() if k != "wall_time_s"}
            for row in state["counters"]["eval_rows"]
        ]
        for state in (new, old)
    ]
    assert untimed[0] == untimed[1]


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory) -> tuple[Path, list[str]]:
    """An uninterrupted smoke run, and the name of every file it wrote, in order."""
    folder = tmp_path_factory.mktemp("reference") / "run"
    written: list[str] = []
    real = run_format.atomic_write_bytes

    def recording(path, data):
        written.append(Path(path).name)
        real(path, data)

    run_format.atomic_write_bytes = recording
    try:
        trainer.train(compose_config(*SMOKE), folder)
    finally:
        run_format.atomic_write_bytes = real
    return folder, written


def final_commit(written: list[str]) -> list[int]:
    """Indices of the writes after the last batch's collection: its evaluation's best
    policy (if better), the CSVs, the checkpoint, the CSVs again and the summary."""
    before_last = max(i for i, name in enumerate(written[:-1]) if name == "checkpoint.pt")
    before_last = max(i for i, name in enumerate(written[:before_last]) if name == "checkpoint.pt")
    return list(range(before_last + 1, len(written)))


class Killed(BaseException):
    """Stands for kill -9: nothing after it runs, no except clause cleans up."""


def test_a_crash_at_any_write_of_the_final_commit_reruns_to_the_uninterrupted_files(
    reference_run, tmp_path, monkeypatch
):
    reference, written = reference_run
    indices = final_commit(written)
    assert [written[i] for i in indices][-1] == "summary.json" and len(indices) >= 4
    for index in indices:
        folder = tmp_path / f"crash_at_{index}_{written[index]}"
        calls = {"n": 0}
        real = run_format.atomic_write_bytes

        def crashing(path, data, index=index, calls=calls, real=real):
            calls["n"] += 1
            if calls["n"] - 1 == index:
                raise Killed  # before the rename: the old file (if any) stays
            real(path, data)

        monkeypatch.setattr(run_format, "atomic_write_bytes", crashing)
        with pytest.raises(Killed):
            trainer.train(compose_config(*SMOKE), folder)
        monkeypatch.setattr(run_format, "atomic_write_bytes", real)
        assert RunFolder(folder).finished_summary() is None, written[index]
        trainer.train(compose_config(*SMOKE), folder)
        assert_same_run(folder, reference)


def test_eval_csv_short_of_the_summary_is_resumed_not_skipped(reference_run, tmp_path, capsys):
    """The issue's smallest form: the last line of eval.csv gone, the summary kept."""
    reference, _ = reference_run
    folder = tmp_path / "run"
    trainer.train(compose_config(*SMOKE), folder)
    lines = (folder / "eval.csv").read_text().splitlines(keepends=True)
    (folder / "eval.csv").write_text("".join(lines[:-3]))
    key = RunKey("paper", "dqn", 3, 0)
    with pytest.raises(CorruptRunError, match=r"eval\.csv ends at frame 400 .* frame 1600"):
        load_run(folder, key)  # the report refuses it by name
    trainer.train(compose_config(*SMOKE), folder)
    out = capsys.readouterr().out
    assert "[incomplete]" in out and "[skip]" not in out and "[resume]" in out
    assert_same_run(folder, reference)


def test_a_summary_without_its_csvs_behind_it_is_not_finished(tmp_path):
    folder = tmp_path / "run"
    trainer.train(compose_config(*SMOKE), folder)
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["evaluations"] == 5 and summary["batches"] == 4
    assert RunFolder(folder).incomplete(summary) is None
    (folder / "train.csv").unlink()
    assert "train.csv is missing" in RunFolder(folder).incomplete(summary)
    assert RunFolder(folder).finished_summary() is None


def test_a_resume_rewrites_csvs_that_ran_past_the_checkpoint(tmp_path, monkeypatch):
    """Killed between the CSVs and the checkpoint that covers them: the CSVs are ahead;
    the resume rewrites them from the checkpoint and the rows are never doubled."""
    folder = tmp_path / "run"
    real = run_format.atomic_write_bytes
    seen = {"checkpoints": 0}

    def die_at_third_checkpoint(path, data):
        if Path(path).name == "checkpoint.pt":
            seen["checkpoints"] += 1
            if seen["checkpoints"] == 3:
                raise Killed
        real(path, data)

    monkeypatch.setattr(run_format, "atomic_write_bytes", die_at_third_checkpoint)
    with pytest.raises(Killed):
        trainer.train(compose_config(*SMOKE), folder)
    assert [r["frames"] for r in read_csv(folder / "eval.csv")][-1] == "1200"
    monkeypatch.setattr(run_format, "atomic_write_bytes", real)
    monkeypatch.setattr(cell_module.Cell, "collect", lambda self: (_ for _ in ()).throw(Killed))
    with pytest.raises(Killed):  # stop right after the resume's rebuild
        trainer.train(compose_config(*SMOKE), folder)
    assert [r["frames"] for r in read_csv(folder / "eval.csv")] == ["0", "400", "800"]


def cli(run_dir: Path, frames: int = 2000) -> list[str]:
    return [sys.executable, "-m", "benchmarks.train", "algo=dqn", "budget=smoke",
            f"budget.total_frames={frames}", "budget.eval_every=400",
            "budget.checkpoint_every=400", "threads=1", "progress=false",
            f"hydra.run.dir={run_dir}"]  # fmt: skip


def test_kill_9_mid_run_then_rerun_gives_the_uninterrupted_files(tmp_path):
    reference = subprocess.run(cli(tmp_path / "reference"), cwd=ROOT, capture_output=True,
                               text=True, timeout=300)  # fmt: skip
    assert reference.returncode == 0, reference.stderr[-2000:]
    run_dir = tmp_path / "killed"
    process = launch_until_checkpoint(
        cli(run_dir), run_dir, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    time.sleep(0.3)  # somewhere in the next batch or write
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=60)
    again = subprocess.run(cli(run_dir), cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    assert not list(run_dir.glob(".*.tmp"))
    assert_same_run(run_dir, tmp_path / "reference")


# -- identity by content -------------------------------------------------------------------
TARGETS_HEADER = "id,determinate,x,y\n"


def test_a_changed_targets_file_is_another_run_named_with_both_hashes(tmp_path):
    targets = tmp_path / "targets.csv"
    targets.write_text(TARGETS_HEADER + "".join(f"{i},true,{10 + i},{20 + i}\n" for i in range(15)))
    overrides = ("algo=random", "budget=smoke", f"env.targets_file={targets}")
    first = trainer.train(compose_config(*overrides, "seed=0"), tmp_path / "seed0")
    targets.write_text(TARGETS_HEADER + "0,true,10,20\n")
    second = trainer.train(compose_config(*overrides, "seed=1"), tmp_path / "seed1")
    assert first["fingerprint"] != second["fingerprint"]
    assert first["inputs"]["env.targets_file"] != second["inputs"]["env.targets_file"]
    recorded = (tmp_path / "seed0" / "config.yaml").read_text()
    assert first["inputs"]["env.targets_file"] in recorded
    with pytest.raises(RunConfigMismatch) as raised:  # the finished seed 0 is not skipped
        trainer.train(compose_config(*overrides, "seed=0"), tmp_path / "seed0")
    message = str(raised.value)
    assert "env.targets_file" in message
    assert first["inputs"]["env.targets_file"] in message
    assert second["inputs"]["env.targets_file"] in message


def test_a_config_naming_no_file_keeps_the_fingerprint_it_had(tmp_path):
    """The committed grids use the shipped targets: no `inputs`, the same identity."""
    summary = trainer.train(compose_config("algo=random", "budget=smoke"), tmp_path)
    assert "inputs" not in summary
    assert "inputs" not in (tmp_path / "config.yaml").read_text()


# -- resource and precision limits ---------------------------------------------------------
def test_a_config_far_above_the_machines_memory_is_refused_before_any_allocation(
    tmp_path, monkeypatch
):
    def no_env(*args, **kwargs):
        raise AssertionError("an env was built for a refused config")

    monkeypatch.setattr(cell_module, "make_env", no_env)
    cfg = compose_config("algo=random", "env.n_uavs=500", "env.rho0=0", "env.spawn=random")
    with pytest.raises(ResourceError) as raised:
        check_memory(cfg, available=8 * 2**30)
    message = str(raised.value)
    for field in ("env.n_uavs=500", "budget.num_envs", "budget.eval_episodes", "GiB"):
        assert field in message
    if estimate_memory(cfg).total > (os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")):
        with pytest.raises(ResourceError):
            trainer.train(cfg, tmp_path / "run")
        assert not (tmp_path / "run").exists()


def test_the_memory_estimate_grows_with_what_a_run_holds():
    small = estimate_memory(compose_config("algo=dqn", "env.n_uavs=3")).total
    more_uavs = estimate_memory(compose_config("algo=dqn", "env.n_uavs=20")).total
    more_envs = estimate_memory(compose_config("algo=dqn", "budget.num_envs=64")).total
    seeds = estimate_memory(compose_config("algo=dqn"), copies=3).total
    assert small < more_uavs and small < more_envs and small < seeds
    check_memory(compose_config("algo=dqn"), available=64 * 2**30)  # the default fits


def test_a_map_too_large_for_float32_steps_is_refused_naming_width_height_and_speed():
    with pytest.raises(ConfigError, match=r"width and height .* speed"):
        EnvConfig(width=1e9, height=1e9).validate()
    EnvConfig(width=8192.0, height=8192.0).validate()
    with pytest.raises(ConfigError, match="speed"):
        EnvConfig(width=100.0, height=100.0, speed=0.01).validate()
    # Just inside the limit a UAV at the far corner still moves by its step.
    env = UAVSearchEnv(n_uavs=1, width=8192.0, height=8192.0, spawn="edge", seed=0)
    start = env.set_world(positions=torch.tensor([[[8000.0, 8000.0]]]))
    start["agents", "action"] = torch.zeros(1, 1, dtype=torch.long)
    moved = env.step(start)["next", "state"][0, :2] * 8192.0 - torch.tensor([8000.0, 8000.0])
    torch.testing.assert_close(moved.norm(), torch.tensor(1.0), rtol=0, atol=2e-3)


@pytest.mark.parametrize(
    ("override", "field"), [("out_dir=", "out_dir"), ("env.name=../evil", "env.name")]
)
def test_bad_names_and_seeds_are_refused_before_hydra_creates_a_folder(override, field, tmp_path):
    out = [] if override.startswith("out_dir=") else [f"out_dir={tmp_path / 'out'}"]
    command = [sys.executable, "-m", "benchmarks.train", "algo=random", "budget=smoke",
               *out, override]  # fmt: skip
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert result.returncode == 2, result.stderr[-2000:]
    assert field in result.stderr and "Traceback" not in result.stderr
    assert [p.name for p in tmp_path.iterdir()] == []
    assert not Path("/smoke").exists()


@pytest.mark.parametrize(
    ("override", "field"),
    [("out_dir=/", "out_dir"), ("budget.name=a/b", "budget.name"), ("seeds=[0,0]", "seeds"),
     ("seeds=[1,2]", "seed must be one of seeds")],
)  # fmt: skip
def test_the_checks_before_any_folder_cover_names_and_seeds(override, field):
    """What `${checked:}` runs (the CLI cases above show it runs before any folder)."""
    with pytest.raises(ConfigValueError, match=re.escape(field)):
        compose_config("algo=random", override).validate()


def test_full_error_shows_the_trace(tmp_path):
    command = [sys.executable, "-m", "benchmarks.train", "algo=random", "seeds=[0,0]"]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300,
                            env={**os.environ, "HYDRA_FULL_ERROR": "1"})  # fmt: skip
    assert result.returncode != 0 and "Traceback" in result.stderr and "seeds" in result.stderr


def test_duplicate_seeds_and_a_job_seed_outside_seeds_are_config_errors():
    with pytest.raises(ConfigValueError, match="repeat"):
        compose_config("seeds=[3,3]", "seed=3").validate()
    with pytest.raises(ConfigValueError, match="one of seeds"):
        compose_config("seeds=[1,2]", "seed=0").validate()


def test_frames_rounded_up_to_whole_batches_are_printed(tmp_path, capsys):
    summary = trainer.train(
        compose_config("algo=random", "budget=smoke", "budget.total_frames=401"), tmp_path
    )
    assert summary["frames"] == 800
    assert "budget.total_frames=401" in capsys.readouterr().out


# -- one trainer per folder, corrupt files -------------------------------------------------
def test_a_second_trainer_on_a_locked_folder_is_refused_naming_it(tmp_path):
    holder = RunFolder(tmp_path / "run")
    holder.lock()
    holder.take_over()
    with pytest.raises(
        RunFolderBusy, match=rf"{tmp_path / 'run'} is being trained .*pid {os.getpid()}"
    ):
        trainer.train(compose_config("algo=random", "budget=smoke"), tmp_path / "run")
    holder.unlock()
    summary = trainer.train(compose_config("algo=random", "budget=smoke"), tmp_path / "run")
    assert summary["status"] == "finished"
    # Other cells are unaffected, and a lock left by a dead process is taken over.
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / ".lock").write_text("pid 999999 on elsewhere\n")
    (tmp_path / "other" / ".checkpoint.pt.x1y2.tmp").write_bytes(b"\0" * 2048)
    trainer.train(compose_config("algo=random", "budget=smoke"), tmp_path / "other")
    assert not list((tmp_path / "other").glob(".*.tmp"))


def test_a_cli_trainer_exits_2_while_another_trains_the_folder(tmp_path):
    run_dir = tmp_path / "run"
    first = subprocess.Popen(cli(run_dir, frames=80_000), cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 240
    while "pid" not in ((run_dir / ".lock").read_text() if (run_dir / ".lock").exists() else ""):
        assert first.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    second = subprocess.run(cli(run_dir), cwd=ROOT, capture_output=True, text=True, timeout=300)
    first.kill()
    first.communicate(timeout=60)
    assert second.returncode == 2 and "being trained by another process" in second.stderr


@pytest.mark.parametrize(
    ("name", "content", "expected"),
    [("summary.json", "{garbled", r"summary\.json is not valid JSON"),
     ("checkpoint.pt", "garbled", r"checkpoint\.pt cannot be read"),
     ("config.yaml", "a: [unclosed", r"config\.yaml cannot be read"),
     ("config.yaml", None, r"no config\.yaml")],
)  # fmt: skip
def test_a_corrupt_file_is_named_with_the_next_step(name, content, expected, tmp_path):
    cfg = compose_config("algo=random", "budget=smoke")
    trainer.train(cfg, tmp_path / "run")
    if name == "checkpoint.pt":
        (tmp_path / "run" / "summary.json").unlink()  # only an unfinished run reads it
    path = tmp_path / "run" / name
    path.unlink()
    if content is not None:
        path.write_text(content)
    with pytest.raises(CorruptRunFolder, match=expected) as raised:
        trainer.train(cfg, tmp_path / "run")
    advice = str(raised.value)
    if name == "config.yaml":  # nothing says which config made the outputs: move them aside
        assert "overwrite=true" in advice
        cfg = compose_config("algo=random", "budget=smoke", "overwrite=true")
    else:  # the config is known: the named file is deleted and the run resumes or re-trains
        assert "delete it and rerun" in advice
        path.unlink()
    assert trainer.train(cfg, tmp_path / "run")["status"] == "finished"
    assert bool(list(tmp_path.glob("run.replaced-*"))) == (name == "config.yaml")


# -- the report ------------------------------------------------------------------------------
def test_the_report_compares_what_a_budget_is_not_its_label(tmp_path):
    sweep, out = tmp_path / "sweep", tmp_path / "out"
    make_run(sweep, "dqn", 3, 0, budget="smoke", curve=learning_curve(8.0, 0, (0, 800, 1600)))
    make_run(sweep, "random", 3, 0, budget="smoke",
             curve=learning_curve(7.0, 0, (0, 4000, 8000, 40000)))  # fmt: skip
    with pytest.raises(ReportError, match=r"mixes 2 budgets.*1600 frames.*40000 frames"):
        build_report(sweep, out, algos=["dqn", "random"], n_uavs=[3], reps=50)
    assert not out.exists() or not (out / "missing.txt").exists()
    report = build_report(sweep, out, algos=["dqn", "random"], n_uavs=[3], reps=50,
                          mixed_budgets=True)  # fmt: skip
    assert len(report.results) == 2


def test_the_report_writes_nothing_into_a_folder_it_refuses(tmp_path):
    sweep = tmp_path / "sweep"
    make_run(sweep, "dqn", 3, 0, algo_config={"lr": 1e-3})
    make_run(sweep, "dqn", 3, 1, algo_config={"lr": 1e-4})
    with pytest.raises(ReportError, match="mixes configs"):
        build_report(sweep, algos=["dqn"], n_uavs=[3], reps=50)
    assert not (sweep / "missing.txt").exists()
