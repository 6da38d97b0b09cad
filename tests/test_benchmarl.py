"""The BenchMARL extra (benchmarl_task/).

The smoke tests run the BenchMARL runner in its own venv (`.venv-benchmarl`, made by
`make benchmarl`) and are skipped where that venv does not exist. The other tests run
in the main venv and take about a second: they check that the pieces `benchmarl_task`
repeats from `algos` (it cannot import `algos` under BenchMARL's older torchrl) still
agree with the originals, so a BenchMARL run is evaluated and recorded exactly like ours.
"""

from __future__ import annotations

import math
import os
import subprocess
from dataclasses import asdict
from pathlib import Path

import pytest
import torch
from tensordict.nn import TensorDictModule
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import check_env_specs

from algos.training import run_folder
from algos.training.components import EVAL_SEED_OFFSET
from algos.training.evaluation import evaluate as our_evaluate
from benchmarks.report.sweep_runs import FinishedRun, RunKey, load_run
from benchmarl_task import evaluation, outputs
from benchmarl_task.scenarios import env_config, scenario_names
from envs import UAVSearchEnv

ROOT = Path(__file__).resolve().parents[1]
BENCHMARL_PY = ROOT / ".venv-benchmarl" / "bin" / "python"
needs_venv = pytest.mark.skipif(
    not BENCHMARL_PY.exists(), reason="no .venv-benchmarl (make benchmarl creates it)"
)


def test_repeated_constants_match_ours():
    assert evaluation.EVAL_SEED_OFFSET == EVAL_SEED_OFFSET


@pytest.mark.parametrize(
    "name", ["EVAL_COLUMNS", "TRAIN_COLUMNS", "atomic_write_text", "write_csv"]
)
def test_both_runners_write_the_one_run_folder_format(name):
    from conf import run_format

    assert getattr(outputs, name) is getattr(run_format, name) is getattr(run_folder, name)


SCENARIOS = [
    "comms", "dynamic", "large", "noisy", "obstacles", "paper", "search", "unknown", "windy"
]  # fmt: skip


def test_every_scenario_is_listed():
    assert scenario_names() == SCENARIOS


@pytest.mark.parametrize("name", SCENARIOS)
def test_scenario_yaml_equals_the_hydra_composition(name, make_config):
    assert name in scenario_names()
    composed = make_config(f"env={name}", "env.n_uavs=4").env
    assert asdict(env_config(name, n_uavs=4)) == asdict(composed)


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_env_the_task_builds_passes_check_env_specs(name):
    """What `UAVSearchClass.get_env_fun` builds (rewards="agents"), for every scenario."""
    env = UAVSearchEnv(num_envs=3, seed=0, config=env_config(name), rewards="agents")
    check_env_specs(env)


@needs_venv
@pytest.mark.parametrize("name", ["noisy", "comms", "windy", "obstacles"])
def test_the_benchmarl_task_of_each_realism_scenario_passes_check_env_specs(name):
    code = (
        "from torchrl.envs.utils import check_env_specs\n"
        "from benchmarl_task.task import UAVSearchTask, make_task\n"
        f"task = make_task({name!r})\n"
        f"assert type(task) is type(UAVSearchTask.{name.upper()}.get_task(config=task.config))\n"
        "check_env_specs(task.get_env_fun(4, False, 0, 'cpu')())\n"
    )
    result = subprocess.run(
        [str(BENCHMARL_PY), "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr[-3000:]


@pytest.mark.parametrize("budget", ["smoke", "default", "long", "paper"])
def test_every_budget_evaluates_on_the_same_episode_count(budget, make_config):
    assert make_config(f"budget={budget}").budget.eval_episodes == evaluation.EVAL_EPISODES


def _fixed_policy(env: UAVSearchEnv) -> TensorDictModule:
    """A deterministic, observation-dependent policy (argmax of a fixed linear map)."""
    generator = torch.Generator().manual_seed(3)
    weight = torch.randn(env.obs_dim, 3, generator=generator)

    def act(observation: torch.Tensor) -> torch.Tensor:
        return (observation @ weight).argmax(-1)

    return TensorDictModule(act, [("agents", "observation")], [("agents", "action")])


def test_evaluation_on_benchmarl_test_env_equals_ours():
    """BenchMARL's test env (our env, rewards="agents", seeded with the run seed, in an
    empty TransformedEnv) reseeded by our protocol sees exactly our evaluation episodes."""
    seed, config = 7, env_config("search", n_uavs=3)
    ours = UAVSearchEnv(num_envs=20, seed=seed + EVAL_SEED_OFFSET, config=config)
    theirs = TransformedEnv(
        UAVSearchEnv(num_envs=20, seed=seed, config=config, rewards="agents"), Compose()
    )
    policy = _fixed_policy(ours)
    expected = our_evaluate(policy, ours, seed + EVAL_SEED_OFFSET, config.t_limit)
    for _ in range(2):  # reseeded identically every time
        got = evaluation.evaluate(policy, theirs, seed + EVAL_SEED_OFFSET, config.t_limit)
        assert got == expected


def _run(algorithm: str, out: Path, *extra: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    command = [str(BENCHMARL_PY), "-m", "benchmarl_task.run", "--algorithm", algorithm]
    command += ["--scenario", "search", "--n-uavs", "3", "--seed", "0", "--out", str(out)]
    return subprocess.run(
        [*command, *extra], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )


@needs_venv
@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["mappo", "qmix"])  # on-policy; off-policy with state
def test_runner_writes_a_run_folder_our_report_reads(algorithm, tmp_path):
    result = _run(algorithm, tmp_path, "--frames", "500", "--eval-every", "500")
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    key = RunKey("search", f"benchmarl_{algorithm}", 3, 0)
    run = load_run(tmp_path / key.name, key)
    assert isinstance(run, FinishedRun), run
    summary = run.summary
    for group in ("final", "best"):
        found = summary[group]["targets_found"]
        assert math.isfinite(found) and 0 <= found <= 15
    assert summary["frames"] == 500 and summary["episodes"] >= 10 and summary["updates"] > 0
    assert summary["versions"]["benchmarl"] == "1.5.2"
    assert summary["versions"]["torchrl"].startswith("0.11")
    assert len(summary["fingerprint"]) == 12
    assert run.curve["frames"].tolist() == [0, 500]  # frame 0, then the end
    train_csv = (tmp_path / key.name / "train.csv").read_text().splitlines()
    assert train_csv[0] == ",".join(run_folder.TRAIN_COLUMNS) and len(train_csv) == 2

    from benchmarks.report.build import build_report

    report = build_report(tmp_path, algos=[key.algo], n_uavs=[3])
    assert report.results["algo"].tolist() == [key.algo]

    if algorithm == "mappo":  # a finished folder: skipped when asked again, kept for others
        again = _run(algorithm, tmp_path, "--frames", "500", "--eval-every", "500")
        assert again.returncode == 0 and "[skip]" in again.stdout, again.stderr[-3000:]
        other = _run(algorithm, tmp_path, "--frames", "1000")
        assert other.returncode == 2 and "budget.total_frames" in other.stderr
        assert load_run(tmp_path / key.name, key).summary == summary
