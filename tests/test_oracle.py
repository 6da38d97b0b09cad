"""The oracle (SPEC §9): prior_seek aimed at the episode's true targets; the ceiling row
of every table, never the normalised score's top.

Measured (100 episodes, seed 0, `unknown`): oracle 14.97 / 15.00 targets for 3 / 5 UAVs,
prior_seek 9.37 / 10.81, so the test asserts a margin of 3.
"""

from __future__ import annotations

import math

import pandas as pd
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict

from algos import AlgoConfig, get_algorithm
from algos.references import TURN_LEFT, TURN_RIGHT
from algos.registry import ALGORITHMS, CEILINGS, NON_LEARNERS, REFERENCES
from algos.training.components import with_transforms
from algos.training.evaluation import evaluate
from benchmarks import reference_policies
from benchmarks.report.build import build_report, normalisers
from benchmarks.report.paper_numbers import display_name
from benchmarks.report.plots import algo_style
from envs import UAVSearchEnv
from envs.dynamics import state_target_positions
from tests.test_report import REPS, make_run

SCENARIOS = {"unknown": {"spawn": "random", "layout": "shifted"}}


def targets_found(name: str, n_uavs: int, episodes: int = 100, seed: int = 0) -> float:
    base = UAVSearchEnv(num_envs=episodes, seed=seed, n_uavs=n_uavs, **SCENARIOS["unknown"])
    algo = get_algorithm(name)(AlgoConfig(name=name), base)
    env = with_transforms(base, algo)
    return evaluate(algo.make_actor(), env, seed, base.config.t_limit)["targets_found"]


def test_the_oracle_is_a_ceiling_entry_not_a_reference():
    cls = ALGORITHMS["oracle"]
    assert cls.ceiling and not cls.reference and not cls.learns
    assert CEILINGS == ("oracle",) and "oracle" not in REFERENCES and "oracle" in NON_LEARNERS
    assert display_name("oracle") == "Oracle"
    assert algo_style("oracle", 0).dashes == ":"  # dotted; references dashed
    assert {algo_style(name, 0).dashes for name in REFERENCES} == {"--"}


@settings(max_examples=10, deadline=None)
@given(n_uavs=st.integers(1, 5), seed=st.integers(0, 2**16), layout=st.sampled_from(
    ["fixed", "shifted"]))  # fmt: skip
def test_state_target_positions_reads_the_episodes_targets(n_uavs, seed, layout):
    env = UAVSearchEnv(num_envs=3, n_uavs=n_uavs, seed=seed, spawn="random", layout=layout)
    state = env.reset().get("state")
    positions = state_target_positions(state, n_uavs, env.config.width, env.config.height)
    torch.testing.assert_close(positions, env.world["targets"])


def test_oracle_steers_to_the_actual_centroid_not_the_listed_one():
    """One UAV at the map centre heading north; the same observation, targets all to its
    west or all to its east: it turns towards them, whatever the targets file lists."""
    env = UAVSearchEnv(num_envs=2, n_uavs=1, seed=0)
    actor = get_algorithm("oracle")(AlgoConfig(name="oracle"), env).make_actor()
    reset = env.reset()
    observation = torch.zeros_like(reset.get(("agents", "observation")))
    observation[..., :4] = torch.tensor([0.5, 0.5, 0.0, 1.0])  # (25, 25), yaw 90 deg
    state = reset.get("state").clone()
    m = env.n_targets
    xs = torch.tensor([[5.0], [45.0]]).expand(2, m)  # row 0 west, row 1 east
    state[:, 4:] = torch.stack([xs / 50, torch.full_like(xs, 0.5), torch.zeros_like(xs)], -1
                               ).reshape(2, 3 * m)  # fmt: skip
    td = TensorDict({("agents", "observation"): observation, "state": state}, batch_size=[2])
    action = actor(td).get(("agents", "action"))
    assert action[:, 0].tolist() == [TURN_LEFT, TURN_RIGHT]


@pytest.mark.parametrize("n_uavs", [3, 5])
def test_the_oracle_finds_more_than_prior_seek_on_unknown(n_uavs):
    oracle, prior = targets_found("oracle", n_uavs), targets_found("prior_seek", n_uavs)
    assert oracle > prior + 3, (oracle, prior)


def test_the_normalised_score_ignores_the_oracle(tmp_path):
    finals = {"random": 7.0, "prior_seek": 12.0, "oracle": 15.0, "dqn": 9.5}
    for algo, found in finals.items():
        for seed in (0, 1):
            make_run(tmp_path, algo, 3, seed, final_targets=found, scenario="unknown")
    report = build_report(tmp_path, algos=list(finals), n_uavs=[3], reps=REPS)
    assert normalisers(report.results, "final")[("unknown", 3)] == (7.0, 12.0)
    scores = report.results.groupby("algo")["final_normalised_score"].mean()
    assert scores["dqn"] == pytest.approx(0.5) and scores["prior_seek"] == pytest.approx(1.0)
    assert scores["oracle"] == pytest.approx(8 / 5)  # above 1: the ceiling over the best ref
    assert "| Oracle |" in report.markdown  # its row stands in the table
    oracle_row = next(line for line in report.markdown.splitlines() if "| Oracle |" in line)
    prior_row = next(line for line in report.markdown.splitlines() if "Prior seek" in line)
    assert "**" not in oracle_row and "**" in prior_row  # the best, the ceiling aside


def test_the_oracle_alone_cannot_define_the_normalised_score(tmp_path):
    for algo, found in {"random": 7.0, "oracle": 15.0, "dqn": 9.0}.items():
        make_run(tmp_path, algo, 3, 0, final_targets=found)
    report = build_report(tmp_path, algos=["random", "oracle", "dqn"], n_uavs=[3], reps=REPS)
    assert report.results["final_normalised_score"].isna().all()


def test_reference_policies_cli_measures_the_oracle(tmp_path):
    out = tmp_path / "references.csv"
    rows = reference_policies.main(["--episodes", "8", "--n-uavs", "3", "--out", str(out)])
    assert {row["algo"] for row in rows} == set(NON_LEARNERS)
    table = pd.read_csv(out)
    unknown = table[table["scenario"] == "unknown"].set_index("algo")["targets_found"]
    assert not math.isnan(unknown["oracle"]) and unknown["oracle"] >= unknown["prior_seek"]
    large = table[table["scenario"] == "large"]  # at its own swarm sizes, not --n-uavs
    assert set(large["n_uavs"]) == {10, 20} and large["targets_found"].between(0, 45).all()
