"""Replays (benchmarks.replay): GIFs of a run's evaluation episodes, bad input, videos.

- A replayed episode is the evaluation's: its GIF has one frame per step plus the reset
  state, its last frame's found count is that episode's, and the batch matches both a
  direct greedy rollout of the checkpoint and the run's final evaluation in eval.csv.
- Non-learners replay without a checkpoint, from a run folder or from `--algo/--scenario`.
- Every bad input is a `ReplayError` naming what is wrong; the CLI exits 2, no traceback.
- `logger=wandb` logs the final policy's first evaluation episode as a GIF video, offline.
"""

from __future__ import annotations

import csv
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from PIL import Image
from torchrl.envs import ExplorationType, set_exploration_type

import algos.training.trainer as trainer
from algos.registry import get_algorithm
from algos.training import components
from algos.training.evaluation import evaluate
from algos.training.training_log import TrainingLogger, make_logger
from benchmarks import demo, replay
from benchmarks.replay_run import ReplayError, load_run, play
from tests.conftest import compose_config

ROOT = Path(__file__).resolve().parents[1]
# One worker trains the shared run once; the tests below only read or copy it.
pytestmark = pytest.mark.xdist_group("replay")


def final_eval(run: Path) -> float:
    with (run / "eval.csv").open() as handle:
        return float(list(csv.DictReader(handle))[-1]["targets_found"])


def train_run(path: Path, *overrides: str) -> Path:
    trainer.train(compose_config("budget=smoke", "env=search", *overrides), path)
    return path


@pytest.fixture(scope="module")
def dqn_run(tmp_path_factory) -> Path:
    return train_run(tmp_path_factory.mktemp("runs") / "dqn", "algo=dqn")


def gif_frames(path: Path) -> int:
    with Image.open(path) as image:
        return image.n_frames


def direct_found(run: Path) -> list[int]:
    """Per-episode targets found of the run's evaluation, computed without the replay code."""
    cfg = compose_config("algo=dqn", "budget=smoke", "env=search")
    seed = cfg.seed + components.EVAL_SEED_OFFSET
    base = components.make_env(cfg, cfg.budget.eval_episodes, seed, "cpu")
    algo = get_algorithm("dqn")(cfg.algo, base)
    env = components.with_transforms(base, algo)
    actor, _, _ = components.make_policy(algo, "cpu")
    loss = algo.make_loss(actor)
    loss.load_state_dict(torch.load(run / "checkpoint.pt", weights_only=True)["loss"])
    assert evaluate(actor, env, seed, cfg.env.t_limit)["targets_found"] == pytest.approx(
        final_eval(run)
    )
    env.set_seed(seed)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(50, actor, break_when_any_done=False)
    done = rollout["next", "done"].squeeze(-1)
    end = done.to(torch.int8).argmax(-1)
    found = rollout["next", "stats", "targets_found"].squeeze(-1)
    return found[torch.arange(done.shape[0]), end].tolist()


def test_replay_reproduces_the_evaluation_episodes(dqn_run, tmp_path):
    result = replay.replay_run(dqn_run, episodes=2, out=tmp_path, progress=False)
    assert result.is_evaluation and result.batch == 20
    assert result.targets_found == direct_found(dqn_run)
    assert sum(result.targets_found) / 20 == pytest.approx(final_eval(dqn_run))
    assert [p.name for p in result.gifs] == ["episode0.gif", "episode1.gif"]
    for k, path in enumerate(result.gifs):
        assert gif_frames(path) == result.episode_length[k] + 1  # the reset state + each step
        trace = result.traces[k]
        assert trace.n_frames == result.episode_length[k] + 1
        assert trace.targets_found == result.targets_found[k]  # the last frame's count
        assert not trace.found[0].any() or trace.n_frames == 1
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


@pytest.mark.parametrize("algo", ["podqn", "qmix", "lawnmower", "keep_yaw"])
def test_every_kind_of_policy_replays_its_evaluation(algo, tmp_path):
    """Recurrent learners (GRU state), a mixer and a stateful reference, no rendering."""
    run = train_run(tmp_path / algo, f"algo={algo}")
    result = play(load_run(run), episodes=1)
    assert sum(result.targets_found) / result.batch == pytest.approx(final_eval(run))


def test_cli_writes_gifs_and_checks_the_final_evaluation(dqn_run, tmp_path, capsys):
    out = tmp_path / "gifs"
    status = replay.main([str(dqn_run), "--episodes", "1", "--out", str(out), "--no-progress"])
    printed = capsys.readouterr().out
    assert status == 0 and (out / "episode0.gif").is_file()
    assert "(the evaluation seed)" in printed and "(matches)" in printed


def test_another_seed_or_a_bigger_batch_is_not_the_evaluation(dqn_run):
    policy = load_run(dqn_run)
    result = play(policy, episodes=1, seed=7)
    assert result.seed == 7 and not result.is_evaluation
    bigger = play(policy, episodes=25)  # row k depends on the batch size: flagged
    assert bigger.batch == 25 and len(bigger.traces) == 25 and not bigger.is_evaluation


def test_reference_policy_replays_without_a_checkpoint(tmp_path):
    run = train_run(tmp_path / "prior_seek", "algo=prior_seek")
    (run / "checkpoint.pt").unlink()
    result = replay.replay_run(run, episodes=1, out=tmp_path / "gifs", progress=False)
    assert sum(result.targets_found) / 20 == pytest.approx(final_eval(run))
    assert gif_frames(result.gifs[0]) == result.episode_length[0] + 1


def test_non_learner_replays_from_a_scenario_without_a_run(tmp_path, capsys):
    argv = ["--algo", "prior_seek", "--scenario", "search", "--n-uavs", "4"]
    status = replay.main([*argv, "--episodes", "1", "--out", str(tmp_path), "--no-progress"])
    assert status == 0 and (tmp_path / "episode0.gif").is_file()
    assert "Prior seek (ref.), search, n=4" in capsys.readouterr().out


def edited_copy(run: Path, tmp_path: Path, old: str, new: str, drop=()) -> Path:
    copy = tmp_path / "edited"
    shutil.copytree(run, copy)
    config = copy / "config.yaml"
    assert old in config.read_text()
    config.write_text(config.read_text().replace(old, new, 1))
    for name in drop:
        (copy / name).unlink()
    return copy


def recorded_line(run: Path, key: str) -> str:
    """The `  <key>: <value>` line of the run's config.yaml (its algo section's)."""
    return re.search(rf"\n  ({key}: \S+)\n", (run / "config.yaml").read_text()).group(1)


def bad_inputs(run: Path, tmp_path: Path):
    """(argv, words the error names) for each bad input of the issue."""
    sweep = tmp_path / "sweep"
    shutil.copytree(run, sweep / "search" / "dqn" / "n3" / "seed0")
    no_checkpoint = tmp_path / "no_checkpoint"
    shutil.copytree(run, no_checkpoint)
    (no_checkpoint / "checkpoint.pt").unlink()
    n4 = edited_copy(run, tmp_path / "n4", "n_uavs: 3", "n_uavs: 4", drop=["summary.json"])
    lr_line, gamma_line = (recorded_line(run, key) for key in ("lr", "gamma"))
    lr = edited_copy(run, tmp_path / "lr", lr_line, "lr: 0.5")  # another value
    algo = edited_copy(run, tmp_path / "algo", "name: dqn", "name: dqn_plus")
    key = edited_copy(run, tmp_path / "key", gamma_line, f"{gamma_line}\n  gama: 0.9")
    return [
        ([str(tmp_path / "nowhere")], ["no run folder", "nowhere"]),
        ([str(sweep)], ["has no config.yaml", "not a run folder", "seed0"]),
        ([str(no_checkpoint)], ["has no checkpoint.pt", "dqn learns"]),
        ([str(n4)], ["does not fit", "env.n_uavs=4", "[64, 15]", "[64, 20]"]),
        ([str(lr)], ["fingerprint", "summary.json", "edited"]),
        ([str(algo)], ["dqn_plus", "not in the registry", "prior_seek"]),
        ([str(key)], ["not a valid config", "gama"]),
        (["--algo", "prior_seek", "--scenario", "moon"], ["unknown scenario 'moon'", "search"]),
        (["--algo", "magic"], ["unknown algo 'magic'", "podqn"]),
        (["--algo", "dqn", "--scenario", "search"], ["dqn learns", "run folder"]),
    ]


def test_each_bad_input_is_a_clear_error(dqn_run, tmp_path, capsys):
    for argv, words in bad_inputs(dqn_run, tmp_path):
        assert replay.main([*argv, "--no-progress"]) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("error: ") and "Traceback" not in err, err
        for word in words:
            assert word in err, (argv, word, err)
    with pytest.raises(ReplayError, match=r"has no checkpoint\.pt"):
        load_run(tmp_path / "no_checkpoint")


def test_the_cli_exits_2_without_a_traceback(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "benchmarks.replay", str(tmp_path / "missing")],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2
    assert "no run folder" in result.stderr and "Traceback" not in result.stderr


def test_wandb_logs_the_final_episode_as_a_video_offline(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.setenv("WANDB_DIR", str(tmp_path))
    trainer.train(compose_config("algo=dqn", "budget=smoke", "logger=wandb"), tmp_path / "run")
    videos = list((tmp_path / "run").rglob("media/videos/**/*.gif"))
    assert len(videos) == 1
    episode = play(load_run(tmp_path / "run"), episodes=1)  # evaluation episode 0, replayed
    assert gif_frames(videos[0]) == episode.episode_length[0] + 1


def test_csv_and_tensorboard_loggers_take_no_video(tmp_path):
    assert not TrainingLogger(None, videos=True).wants_video
    for name in ("csv", "tensorboard"):
        cfg = compose_config("algo=dqn", "budget=smoke", f"logger={name}")
        logger = make_logger(cfg, tmp_path / name)
        assert not logger.wants_video
        logger.log_video(torch.zeros(2, 4, 4, 3, dtype=torch.uint8).numpy(), step=0)  # no-op


def test_report_animates_the_first_seed_of_each_algorithm(tmp_path, dqn_run, capsys):
    from benchmarks.report import cli as report

    sweep = tmp_path / "sweep"
    for seed in (1, 0):
        folder = sweep / "search" / "prior_seek" / "n3" / f"seed{seed}"
        train_run(folder, "algo=prior_seek", f"seed={seed}")
    unusable = sweep / "search" / "dqn" / "n3" / "seed0"
    shutil.copytree(dqn_run, unusable)
    (unusable / "checkpoint.pt").unlink()  # reported and skipped, never fatal
    assert report.main([str(sweep), "--animations", "--out", str(tmp_path / "report")]) == 0
    gifs = sorted(p.name for p in (tmp_path / "report" / "animations").glob("*.gif"))
    assert gifs == ["search_prior_seek_n3.gif"]
    assert "has no checkpoint.pt" in capsys.readouterr().err


def test_demo_animates_random_beside_prior_seek(tmp_path, capsys):
    out = tmp_path / "demo" / "map.png"
    demo.main(["--episodes", "1", "--seed", "0", "--out", str(out), "--animate"])
    gif = out.parent / "search_random_vs_prior_seek.gif"
    printed = capsys.readouterr().out
    assert "Prior seek (ref.), search, n=3, seed 0: 15/15 targets" in printed
    with Image.open(gif) as image:
        assert image.n_frames == 51 and image.size[0] > image.size[1] * 2  # two panels
