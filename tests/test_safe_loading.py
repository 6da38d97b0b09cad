"""Issue 43, defect 2: a run folder's .pt files are loaded with `weights_only=True`.

Run folders are what people share, so a crafted `checkpoint.pt` or `best_policy.pt` must
run nothing on resume, replay, report --absolute or the end-of-run evaluation: each
loader is given a pickle whose unpickling would create a file, and must refuse it with
one line naming the file, the marker file never appearing.
"""

from __future__ import annotations

import io
import pathlib
import subprocess
import sys

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

import algos.training.trainer as trainer
from algos.training.components import plain_tensordict, tensordict_from_plain
from algos.training.run_folder import CorruptRunFolder, RunFolder
from benchmarks.replay_run import ReplayError, load_run
from benchmarks.report.absolute_metric import measure
from conf.run_identity import run_record
from tests.conftest import compose_config

ROOT = pathlib.Path(__file__).resolve().parents[1]
OVERRIDES = ("algo=dqn", "budget=smoke")


class Touch:
    """Unpickles into `Path(marker).touch()`: proof that loading ran code."""

    def __init__(self, marker: pathlib.Path):
        self.marker = marker

    def __reduce__(self):
        return pathlib.Path.touch, (self.marker,)


def run_folder_with(tmp_path, name: str, payload, run=None) -> tuple[pathlib.Path, pathlib.Path]:
    """(an unfinished dqn run folder (`run`, default tmp_path/run) whose `name` is
    `payload`, the marker's path)."""
    run = run or tmp_path / "run"
    run.mkdir(parents=True)
    cfg = compose_config(*OVERRIDES)
    (run / "config.yaml").write_text(OmegaConf.to_yaml(run_record(cfg)))
    torch.save(payload, run / name)
    return run, tmp_path / "marker"


def crafted(tmp_path) -> dict:
    return {"frames": 0, "counters": {}, "loss": Touch(tmp_path / "marker")}


def test_a_crafted_checkpoint_runs_nothing_on_resume(tmp_path):
    run, marker = run_folder_with(tmp_path, "checkpoint.pt", crafted(tmp_path))
    with pytest.raises(CorruptRunFolder, match=r"checkpoint\.pt .*nothing in it ran") as error:
        trainer.train(compose_config(*OVERRIDES), run)
    assert not marker.exists()
    assert "\n" not in str(error.value) and "refused: getattr" in str(error.value)


def test_the_train_cli_refuses_a_crafted_checkpoint_with_exit_2(tmp_path):
    run = tmp_path / "out" / "smoke" / "paper" / "dqn" / "n3" / "seed0"
    run, marker = run_folder_with(tmp_path, "checkpoint.pt", crafted(tmp_path), run)
    command = [sys.executable, "-m", "benchmarks.train", *OVERRIDES, "progress=false",
               f"out_dir={tmp_path / 'out'}"]  # fmt: skip
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "checkpoint.pt" in lines[0], done.stderr
    assert not marker.exists()


def test_a_crafted_best_policy_runs_nothing_at_the_end_of_training(tmp_path):
    """A resumed run ends by re-evaluating best_policy.pt (the absolute metric)."""
    cfg = compose_config(*OVERRIDES, "budget.absolute_episodes=4")
    run, marker = tmp_path / "run", tmp_path / "marker"
    trainer.train(cfg, run)
    (run / "summary.json").unlink()  # unfinished again: the rerun resumes at the last frame
    torch.save(crafted(tmp_path), run / "best_policy.pt")
    with pytest.raises(CorruptRunFolder, match=r"best_policy\.pt .*nothing in it ran"):
        trainer.train(cfg, run)
    assert not marker.exists()
    with pytest.raises(CorruptRunFolder, match=r"best_policy\.pt .*nothing in it ran"):
        RunFolder(run).load_best_policy()
    assert not marker.exists()


def test_a_crafted_checkpoint_runs_nothing_on_replay(tmp_path):
    run, marker = run_folder_with(tmp_path, "checkpoint.pt", crafted(tmp_path))
    with pytest.raises(ReplayError, match=r"checkpoint\.pt .*nothing in it ran") as error:
        load_run(run)
    assert not marker.exists()
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("name", ["best_policy.pt", "checkpoint.pt"])
def test_a_crafted_policy_runs_nothing_on_report_absolute(tmp_path, name):
    run, marker = run_folder_with(tmp_path, name, crafted(tmp_path))
    with pytest.raises(CorruptRunFolder, match=rf"{name.replace('.', '[.]')} .*nothing in it ran"):
        measure(run)
    assert not marker.exists()


def test_a_checkpoint_of_the_pickled_tensordict_format_is_refused_naming_the_remedy(tmp_path):
    """Older checkpoints pickled the replay buffer as a TensorDict: a class the safe loader
    is allowed to rebuild (tensordict allowlists it), but not what this suite writes."""
    old = {"counters": {}, "buffer": {"data": TensorDict({"x": torch.zeros(2)}, [2])}}
    run, _ = run_folder_with(tmp_path, "checkpoint.pt", old)
    with pytest.raises(CorruptRunFolder, match=r"checkpoint\.pt holds a .*TensorDict.*delete it"):
        RunFolder(run).load_checkpoint()


def test_the_buffer_snapshot_is_plain_and_keeps_key_order_and_nested_batch_sizes():
    data = TensorDict(
        {"agents": TensorDict({"obs": torch.rand(4, 3, 2)}, [4, 3]), "done": torch.zeros(4, 1)},
        [4],
    )
    plain = plain_tensordict(data)
    rebuilt = tensordict_from_plain(torch.load(_saved(plain), weights_only=True))
    assert list(rebuilt.keys(True, True)) == list(data.keys(True, True))
    assert rebuilt["agents"].batch_size == torch.Size([4, 3])
    assert (rebuilt == data).all()


def _saved(value) -> io.BytesIO:
    buffer = io.BytesIO()
    torch.save(value, buffer)
    buffer.seek(0)
    return buffer
