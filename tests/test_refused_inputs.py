"""Issue 43, defects 9, 10 and 11 (obstacles): a refused input leaves nothing on disk and
is one line, never a traceback.

A bad or missing obstacles file is refused before any run folder exists (a folder would
record the bad file's hash and refuse the corrected rerun at the same path); an out_dir
that cannot be written, or a disk that fills mid-run, is one line naming the path and
the OS error, exit status 2 from the CLI; a disc covering the whole map is blamed, not
rho0 and the UAV count.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

import algos.training.trainer as trainer
from envs import UAVSearchEnv
from envs.config import ConfigError, EnvConfig
from tests.conftest import compose_config

ROOT = Path(__file__).resolve().parents[1]
GOOD = "x,y,radius\n30,30,3\n"
BAD = "x,y,radius\n30,30,abc\n"
FULL_DISK = """
import errno, os, runpy, sys
real = os.replace
def full(src, dst, *args, **kwargs):  # a disk that fills once the run folder is written
    if "seed0" in str(dst):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    return real(src, dst, *args, **kwargs)
os.replace = full
sys.argv = ["benchmarks.train", *sys.argv[1:]]
runpy.run_module("benchmarks.train", run_name="__main__")
"""


def cli(*overrides: str, script: str | None = None) -> subprocess.CompletedProcess:
    head = ["-c", textwrap.dedent(script)] if script else ["-m", "benchmarks.train"]
    command = [sys.executable, *head, "algo=random", "budget=smoke", "progress=false", *overrides]
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)


def one_line(run: subprocess.CompletedProcess) -> str:
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    return lines[0]


@pytest.mark.parametrize(("content", "expected"), [(BAD, "line 2"), (None, "cannot be read")])
def test_a_bad_or_missing_obstacles_file_leaves_no_folder_and_the_fix_then_trains(
    tmp_path, content, expected
):
    discs = tmp_path / "discs.csv"
    if content is not None:
        discs.write_text(content)
    cfg = compose_config("algo=random", "budget=smoke", f"env.obstacles_file={discs}")
    with pytest.raises(ConfigError, match=rf"obstacles_file '{discs}'.*{expected}"):
        trainer.train(cfg, tmp_path / "run")
    assert not (tmp_path / "run").exists()
    discs.write_text(GOOD)
    assert trainer.train(cfg, tmp_path / "run")["status"] == "finished"


@pytest.mark.parametrize("content", [BAD, None])
def test_the_cli_refuses_a_bad_or_missing_obstacles_file_before_any_folder(tmp_path, content):
    discs = tmp_path / "discs.csv"
    if content is not None:
        discs.write_text(content)
    run = cli(f"env.obstacles_file={discs}", f"out_dir={tmp_path / 'out'}")
    assert one_line(run).startswith(f"error: obstacles_file '{discs}'")
    assert not (tmp_path / "out").exists()


def test_an_out_dir_under_a_regular_file_is_one_line_exit_2(tmp_path):
    (tmp_path / "file").write_text("")
    line = one_line(cli(f"out_dir={tmp_path / 'file' / 'out'}"))
    assert f"out_dir='{tmp_path / 'file' / 'out'}'" in line and "is a file" in line


def test_a_full_disk_mid_run_is_one_line_naming_the_file(tmp_path, monkeypatch):
    real = os.replace

    def full(src, dst, *args, **kwargs):
        if Path(dst).name == "eval.csv":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(src, dst, *args, **kwargs)

    from conf.run_format import WriteError  # here: the name is what the test asks for

    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(WriteError) as error:
        trainer.train(compose_config("algo=random", "budget=smoke"), tmp_path / "run")
    message = str(error.value)
    assert "\n" not in message and error.value.errno == errno.ENOSPC
    assert f"cannot write {tmp_path / 'run' / 'eval.csv'}: No space left on device" in message
    assert not list((tmp_path / "run").glob(".*.tmp"))  # the temporary file is gone too


def test_the_cli_exits_2_with_one_line_on_a_full_disk(tmp_path):
    line = one_line(cli(f"out_dir={tmp_path}", script=FULL_DISK))
    assert line.startswith(f"error: cannot write {tmp_path}/smoke/paper/random/n3/seed0/")
    assert "No space left on device" in line


def write_discs(path: Path, rows) -> str:
    path.write_text("x,y,radius\n" + "".join(f"{x},{y},{r}\n" for x, y, r in rows))
    return str(path)


def test_a_disc_covering_the_whole_map_is_named_not_rho0(tmp_path):
    discs = write_discs(tmp_path / "discs.csv", [(5, 5, 1), (25, 25, 40)])
    config = EnvConfig(spawn="random", obstacles_file=discs)
    with pytest.raises(ConfigError, match=r"obstacles_file .*disc 2 .*covers the whole") as error:
        UAVSearchEnv(num_envs=2, config=config)
    assert "rho0" not in str(error.value)


def test_discs_that_together_cover_the_map_blame_the_obstacles_not_rho0(tmp_path):
    grid = [(x, y, 8) for x in range(0, 51, 10) for y in range(0, 51, 10)]
    config = EnvConfig(spawn="random", obstacles_file=write_discs(tmp_path / "discs.csv", grid))
    with pytest.raises(ConfigError, match=r"outside the discs of obstacles_file") as error:
        UAVSearchEnv(num_envs=2, config=config)
    assert "rho0" not in str(error.value)


# -- PettingZoo actions: integers in range, for exactly the live agents ----------------------
@pytest.fixture
def pz_env():
    from envs import UAVSearchParallelEnv

    env = UAVSearchParallelEnv(n_uavs=2, seed=0)
    env.reset()
    return env


@pytest.mark.parametrize(
    ("action", "error"),
    [(1.7, TypeError), ("1", TypeError), (True, TypeError), (np.bool_(True), TypeError),
     (np.float32(1.0), TypeError), (torch.tensor(1.0), TypeError), (np.array(True), TypeError),
     (-1, ValueError), (3, ValueError), (np.int64(3), ValueError)],
)  # fmt: skip
def test_a_pettingzoo_action_that_is_no_integer_in_range_is_refused_naming_the_agent(
    pz_env, action, error
):
    with pytest.raises(error, match=r"actions must be integers in \{0, 1, 2\}: uav_1 got"):
        pz_env.step({"uav_0": 0, "uav_1": action})


def test_a_missing_live_agent_or_an_extra_key_is_refused_naming_it(pz_env):
    with pytest.raises(KeyError, match=r"missing actions for \['uav_1'\].*live agents"):
        pz_env.step({"uav_0": 0})
    with pytest.raises(KeyError, match=r"not live: \['uav_2'\]"):
        pz_env.step({"uav_0": 0, "uav_1": 0, "uav_2": 0})


@pytest.mark.parametrize("action", [1, np.int64(1), np.array(1), torch.tensor(1), np.uint8(1)])
def test_integer_actions_of_every_kind_policies_return_are_accepted(pz_env, action):
    pz_env.step({"uav_0": action, "uav_1": action})
    assert pz_env.batched_env.world["t"][0] == 1
