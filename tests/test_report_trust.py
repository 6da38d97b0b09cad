"""What the report believes (issue 43): one scenario label is one experiment, summary.json
agrees with the files it summarises, a killed report leaves one whole output set, and
`--last-evals` asks for evaluations a run has."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from benchmarks.report import output_set, plots
from benchmarks.report.build import build_report
from benchmarks.report.cli import main
from benchmarks.report.sweep_runs import (
    CorruptRunError,
    ReportError,
    check_scenarios,
    discover_runs,
)
from conf.scenario_label import check_env_name, preset_env
from envs.config import ConfigError
from tests.conftest import compose_config
from tests.test_report import learning_curve, make_run

ROOT = Path(__file__).resolve().parents[1]
REPS = 50
NOISY = {"detect_prob": 0.8, "detect_falloff": 0.5, "false_alarm_prob": 0.05}


def _edit_json(path: Path, edit) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


# -- 3: a label is an experiment ------------------------------------------------------------
def test_env_name_naming_another_preset_is_refused_before_any_folder(tmp_path):
    command = [sys.executable, "-m", "benchmarks.train", "algo=random", "budget=smoke",
               "env=noisy", "env.name=search", f"out_dir={tmp_path / 'out'}"]  # fmt: skip
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert result.returncode == 2, result.stderr[-2000:]
    error = result.stderr.strip().splitlines()
    assert len(error) == 1 and "Traceback" not in result.stderr
    assert "env.name=search" in error[0] and "conf/env/search.yaml" in error[0]
    assert "env.detect_prob (search: 1.0, here: 0.8)" in error[0]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "overrides",
    [
        ("env=search", "env.detect_prob=0.5"),  # lands in search@env.detect_prob=0.5
        ("env=noisy",),
        ("env=noisy", "env.name=search", *(f"env.{k}={v}" for k, v in NOISY.items())),
        ("env=noisy", "env.name=my_label"),  # a name no preset has is a label of its own
    ],
)
def test_env_name_agreeing_with_its_preset_outside_the_spelled_keys_is_accepted(overrides):
    config = OmegaConf.to_container(compose_config(*overrides, typed=False), resolve=True)
    check_env_name(config, overrides)


def test_env_name_relabelling_another_preset_is_refused_naming_the_keys():
    overrides = ("env=noisy", "env.name=search", "env.detect_prob=0.8")
    config = OmegaConf.to_container(compose_config(*overrides, typed=False), resolve=True)
    with pytest.raises(ConfigError, match=r"env\.name=search") as caught:
        check_env_name(config, overrides)
    assert "env.detect_falloff" in str(caught.value) and "env.detect_prob" not in str(caught.value)


def test_a_scenario_whose_cells_differ_in_env_is_refused(tmp_path, capsys):
    """Within each cell the configs agree; across the two cells they do not."""
    env = {**preset_env("search")["env"], "name": "custom"}  # a label of no preset
    plain = make_run(tmp_path, "random", 3, 0, scenario="custom", env=env)
    noisy = make_run(tmp_path, "lawnmower", 3, 0, scenario="custom", env={**env, **NOISY})
    with pytest.raises(ReportError, match="scenario custom mixes env configs") as caught:
        check_scenarios([r for r in discover_runs(tmp_path)])
    message = str(caught.value)
    assert str(plain) in message and str(noisy) in message
    assert "env.detect_prob (0.8 vs 1.0)" in message  # the first folder's value first
    assert main([str(tmp_path), "--reps", str(REPS)]) == 2
    assert "mixes env configs" in capsys.readouterr().err
    assert not (tmp_path / "summary.md").exists()


def test_a_run_copied_from_a_variant_folder_into_the_plain_one_is_refused(tmp_path, capsys):
    variant = "search@env.detect_prob=0.5"
    for algo in ("random", "lawnmower"):
        make_run(tmp_path, algo, 3, 0, scenario=variant, env={"detect_prob": 0.5})
    assert len(build_report(tmp_path, reps=REPS).results) == 2  # where it belongs: fine
    shutil.copytree(tmp_path / variant, tmp_path / "search")
    assert main([str(tmp_path), "--scenarios", "search", "--reps", str(REPS)]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'search'}/" in err and "filed under the scenario search" in err
    assert "env.detect_prob (search: 1.0, here: 0.5)" in err


def test_a_config_yaml_edited_after_the_run_is_refused_naming_the_folder(tmp_path):
    run = make_run(tmp_path, "dqn", 3, 0, algo_config={"lr": 1e-4})
    config = OmegaConf.load(run / "config.yaml")
    config.algo.lr = 1e-3
    (run / "config.yaml").write_text(OmegaConf.to_yaml(config))
    with pytest.raises(CorruptRunError, match=r"config\.yaml has fingerprint") as caught:
        build_report(tmp_path, reps=REPS)
    assert caught.value.run_dir == run


# -- 7: the report recomputes what it reports -----------------------------------------------
@pytest.mark.parametrize(
    ("edit", "named"),
    [
        (lambda s: s["final"].update(targets_found=14.9), "final.targets_found is 14.9"),
        (lambda s: s["best"].update(episode_reward=1e4), "best.episode_reward is 10000.0"),
        (lambda s: s["final"].pop("collisions"), "final.collisions is nan"),
        (lambda s: s.update(episodes=s["episodes"] + 1), "summary.json episodes"),
        (lambda s: s.update(updates=s["updates"] * 2), "summary.json updates"),
    ],
)
def test_a_summary_disagreeing_with_eval_csv_is_refused_naming_the_field(
    tmp_path, capsys, edit, named
):
    curve = learning_curve(6.0, 0).assign(out_of_bounds_steps=1.0, collisions=0.25)
    run = make_run(tmp_path, "dqn", 3, 0, curve=curve)
    _edit_json(run / "summary.json", edit)
    assert main([str(tmp_path), "--reps", str(REPS)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: corrupt run folder {run}: ") and "\n" not in err
    assert named in err and "eval.csv" in err


def test_a_summary_within_float32_rounding_of_eval_csv_is_accepted(tmp_path):
    run = make_run(tmp_path, "dqn", 3, 0)
    _edit_json(run / "summary.json", lambda s: s["final"].update(
        targets_found=s["final"]["targets_found"] * (1 + 1e-7)))  # fmt: skip
    assert len(build_report(tmp_path, reps=REPS).results) == 1


def test_every_committed_run_passes_the_reports_checks():
    """The committed grids' summaries, fingerprints and scenario labels all agree."""
    for sweep in sorted(p for p in (ROOT / "results" / "grids").iterdir() if p.is_dir()):
        runs = discover_runs(sweep)  # raises CorruptRunError on a summary that disagrees
        check_scenarios([r for r in runs if hasattr(r, "curve")])
        assert runs, sweep


# -- 8: a killed report leaves the old output set or the new one -----------------------------
def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.mark.parametrize("where", ["own folder", "sweep folder"])
def test_a_report_killed_mid_write_leaves_the_previous_set(tmp_path, monkeypatch, where):
    sweep = tmp_path / "sweep"
    out = tmp_path / "report" if where == "own folder" else sweep
    for seed in (0, 1):
        make_run(sweep, "random", 3, seed, final_targets=5.0 + seed)
    build_report(sweep, out, reps=REPS)
    (out / "absolute_metric.json").write_text("{}\n")  # written by other tools: kept
    (out / "notes.txt").write_text("mine\n")
    before = _snapshot(out)
    make_run(sweep, "random", 3, 2, final_targets=9.0)  # the next report differs

    def killed(*args, **kwargs):
        raise KeyboardInterrupt("killed while drawing")

    monkeypatch.setattr(plots, "render_fig10", killed)
    with pytest.raises(KeyboardInterrupt):
        build_report(sweep, out, reps=REPS)
    assert _snapshot(out) == before
    assert not output_set.staging_of(out).exists() and not output_set.aside_of(out).exists()

    monkeypatch.undo()
    (out / "fig9_gone.png").write_bytes(b"a scenario no longer reported")
    build_report(sweep, out, reps=REPS)
    after = _snapshot(out)
    assert after["summary.md"] != before["summary.md"]
    assert after["notes.txt"] == b"mine\n" and after["absolute_metric.json"] == b"{}\n"
    assert "fig9_gone.png" not in after and set(after) == set(before)


def test_a_report_killed_between_the_two_renames_gets_the_old_set_back(tmp_path):
    out = tmp_path / "report"
    aside, staging = output_set.aside_of(out), output_set.staging_of(out)
    aside.mkdir()
    (aside / "summary.md").write_text("old\n")
    staging.mkdir()
    (staging / "summary.md").write_text("new\n")
    output_set.recover(out)
    assert _snapshot(out) == {"summary.md": b"old\n"}
    assert not aside.exists() and not staging.exists()


# -- 11: --last-evals larger than a run's evaluations ---------------------------------------
def test_last_evals_beyond_a_runs_evaluations_is_refused(tmp_path, capsys):
    run = make_run(tmp_path, "random", 3, 0, curve=learning_curve(7.0, 0, (0, 800, 1600)))
    assert main([str(tmp_path), "--last-evals", "100", "--reps", str(REPS)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after the missing cells' lines
    assert err == (
        f"error: --last-evals 100: run {run} has only 3 evaluations (frame 0 included); "
        "pass --last-evals 3 or fewer"
    )
    assert not (tmp_path / "summary.md").exists()
    assert main([str(tmp_path), "--last-evals", "3", "--reps", str(REPS)]) == 0
    assert main([str(tmp_path), "--reps", str(REPS)]) == 0  # the default takes what there is
