"""PODQN's ablations (SPEC §9): config fields, Table 1 by default, both update paths.

The default network is compared with one built by hand from Table 1's layers, the way
`PODQN.make_network` built it before the ablation fields existed: same modules, same
parameter order, same random draws, so every committed PODQN result stands.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import pytest
import torch
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from torch import nn
from torchrl.data import RandomSampler, SliceSampler
from torchrl.modules import set_recurrent_mode

from algos.losses import TDParams, batch_tensors
from algos.networks import Conv1dFeatures, DuelingHead, recurrent_qnet
from algos.podqn import ABLATIONS, PODQN, PODQNConfig, ablation_labels, ablation_overrides
from algos.registry import NON_LEARNERS
from algos.training import components
from algos.training.stacked import StackedUpdate
from benchmarks.report.paper_numbers import display_name
from conf.checks import ConfigValueError
from conf.run_identity import folder_variant
from envs import UAVSearchEnv
from tests.conftest import (
    CONF_DIR,
    compose_config,
    dry_run_commands,
    make_dry_run,
    registry_lists,
)
from tests.test_train_seeds import learners_with_one_batch

ROOT = Path(__file__).resolve().parents[1]
OBS = ("agents", "observation")
ACTION_VALUE = ("agents", "action_value")


def podqn(n_uavs: int = 3, num_envs: int = 4, **fields) -> PODQN:
    env = UAVSearchEnv(num_envs=num_envs, n_uavs=n_uavs, seed=0)
    return PODQN(PODQNConfig(**fields), env)


def table_1_by_hand(obs_dim: int, hidden: int = 64):
    """PODQN's network as `make_network` built it before the ablation fields."""
    features = Conv1dFeatures(obs_dim)
    pre = nn.Sequential(
        features, nn.Linear(features.out_features, 16), nn.ReLU(), nn.Linear(16, 64), nn.ReLU()
    )
    post = nn.Sequential(nn.Linear(hidden, 64), nn.ReLU(), DuelingHead(64, 3))
    return recurrent_qnet(pre, 64, hidden, post)


@pytest.mark.parametrize("n_uavs", [3, 5])
def test_the_default_network_is_table_1_built_by_hand_draw_for_draw(n_uavs):
    algo = podqn(n_uavs)
    torch.manual_seed(11)
    built = algo.make_network()
    after_built = torch.get_rng_state()
    torch.manual_seed(11)
    by_hand = table_1_by_hand(algo.obs_dim)
    assert torch.equal(after_built, torch.get_rng_state()), "the same number of draws"
    ours, theirs = built.state_dict(), by_hand.state_dict()
    assert list(ours) == list(theirs)  # same parameters, created in the same order
    for key in ours:
        assert torch.equal(ours[key], theirs[key]), key
    env = components.with_transforms(
        UAVSearchEnv(num_envs=6, n_uavs=n_uavs, seed=3, spawn="random"), algo
    )
    with torch.no_grad():
        rollout = env.rollout(60, break_when_any_done=False)  # random actions, 2 episodes
        values = []
        for net in (built, by_hand):
            with set_recurrent_mode(True):
                values.append(net(rollout.select(OBS, "is_init").clone()).get(ACTION_VALUE))
    assert torch.equal(values[0], values[1])


def test_defaults_keep_table_1_training_settings():
    algo = podqn()
    assert algo.recurrent and algo.double_dqn
    loss = algo.make_loss(algo.make_actor())
    assert isinstance(loss, TDParams) and not loss.has_mixer
    assert len(algo.env_transforms()) == 2  # is_init and the GRU's hidden state


def modules_of(algo: PODQN) -> set[type]:
    return {type(m) for m in algo.make_network().modules()}


@settings(max_examples=16, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    front_end=st.sampled_from(["conv", "linear"]),
    dueling=st.booleans(),
    double=st.booleans(),
    recurrent=st.booleans(),
    n_uavs=st.integers(1, 5),
)
def test_each_field_switches_exactly_its_component(front_end, dueling, double, recurrent, n_uavs):
    """Any combination composes: a component is present iff its field says so, and the
    actor still gives every UAV an action from 3 action values."""
    algo = podqn(n_uavs, front_end=front_end, dueling=dueling, double=double, recurrent=recurrent)
    present = modules_of(algo)
    assert (nn.Conv1d in present) == (front_end == "conv")
    assert (DuelingHead in present) == dueling
    assert (nn.GRU in present) == recurrent
    assert algo.recurrent == recurrent and algo.double_dqn == double
    loss = algo.make_loss(algo.make_actor())
    assert isinstance(loss, TDParams) and loss.algo is algo
    env = components.with_transforms(UAVSearchEnv(num_envs=2, n_uavs=n_uavs, seed=0), algo)
    td = algo.make_actor()(env.reset())
    assert td.get(("agents", "action")).shape == (2, n_uavs)
    assert td.get(ACTION_VALUE).shape == (2, n_uavs, 3)


def test_linear_front_end_is_one_linear_to_the_conv_stacks_width():
    algo = podqn(3, front_end="linear")
    first = algo.make_network().pre[0]
    assert isinstance(first, nn.Linear)
    assert (first.in_features, first.out_features) == (15, Conv1dFeatures(15).out_features)


def test_non_recurrent_podqn_replaces_the_gru_by_a_linear_of_its_width():
    default, ablated = podqn(), podqn(recurrent=False)
    gru = next(m for m in default.make_network().modules() if isinstance(m, nn.GRU))
    widths = [(m.in_features, m.out_features) for m in ablated.make_network().modules()
              if isinstance(m, nn.Linear)]  # fmt: skip
    assert (gru.input_size, gru.hidden_size) in widths
    assert ablated.env_transforms() == []  # no hidden state, no episode-start flags


@pytest.mark.parametrize(
    ("field", "value", "allowed"),
    [("front_end", "lstm", "['conv', 'linear']"), ("dueling", "yes", "[True, False]"),
     ("double", 1, "[True, False]"), ("recurrent", None, "[True, False]")],
)  # fmt: skip
def test_a_bad_ablation_value_fails_naming_the_field_and_allowed_values(field, value, allowed):
    with pytest.raises(ConfigValueError) as caught:
        PODQNConfig(**{field: value}).validate()
    assert f"algo.{field}" in str(caught.value) and allowed in str(caught.value)


@pytest.mark.parametrize("field", list(ABLATIONS))
def test_ablation_fields_are_documented(field):
    import ast
    import inspect

    import algos.podqn

    tree = ast.parse(inspect.getsource(algos.podqn))
    body = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "PODQNConfig")
    names = [getattr(getattr(n, "target", None), "id", None) for n in body.body]
    docstring = body.body[names.index(field) + 1]
    assert isinstance(docstring, ast.Expr) and isinstance(docstring.value.value, str)
    assert "\n" not in docstring.value.value.strip()


# -- both update paths -------------------------------------------------------------------
SMOKE = ["budget=smoke", "algo.updates_per_episode=2", "algo.batch_episodes=4"]


@pytest.mark.parametrize("override", ablation_overrides())
def test_the_vmapped_loss_of_each_ablation_equals_its_loss_module(override):
    """The stacked `seeds=[...]` path (plain tensors, positional unpacking of the network)
    computes what the single-seed TorchRL loss computes, seed by seed."""
    cfg = compose_config("algo=podqn", *SMOKE, override)
    parts = learners_with_one_batch(cfg)
    algo = parts[0][0]
    sampler = RandomSampler if override == "algo.recurrent=false" else SliceSampler
    assert isinstance(parts[0][1].sampler, sampler)
    stack = StackedUpdate(algo, cfg, *[[p[i] for p in parts] for i in (2, 4, 3)])
    samples = [components.sample_batch(p[0], p[1], cfg) for p in parts]
    expected = torch.stack([p[2](sample)["loss"] for p, sample in zip(parts, samples, strict=True)])
    tensors = [batch_tensors(sample, algo) for sample in samples]
    batch = {k: torch.stack([t[k] for t in tensors]) for k in tensors[0]}
    torch.testing.assert_close(stack.vmapped_losses(stack.params, stack.targets, batch), expected)


def test_a_non_recurrent_podqn_trains_stacked_as_its_single_runs(tmp_path):
    """End to end through the Hydra config: single runs and `train_seeds` agree."""
    from algos.training import trainer

    overrides = ["algo=podqn", *SMOKE, "algo.recurrent=false"]
    single = trainer.train(compose_config(*overrides, "seed=1"), tmp_path / "single")
    stacked = trainer.train_seeds(
        compose_config(*overrides), {0: tmp_path / "seed0", 1: tmp_path / "seed1"}
    )
    assert single["updates"] == stacked[1]["updates"] > 0
    assert single["fingerprint"] == stacked[1]["fingerprint"]
    losses = [(p / "train.csv").read_text().splitlines()[1].split(",")[2]
              for p in (tmp_path / "single", tmp_path / "seed1")]  # fmt: skip
    assert float(losses[0]) == pytest.approx(float(losses[1]), rel=1e-4)


# -- labels, folders and make ablate ----------------------------------------------------
@pytest.mark.parametrize("override", ablation_overrides())
def test_each_ablation_has_its_own_folder_label_and_display_name(override):
    label = f"podqn{folder_variant([override], 'algo')}"
    assert label in ablation_labels()
    field, value = override.removeprefix("algo.").split("=")
    assert display_name(label) == f"PODQN [{field}={value}]"
    cfg = compose_config("algo=podqn", override)
    assert getattr(cfg.algo, field) == ABLATIONS[field]
    assert getattr(PODQNConfig(), field) != ABLATIONS[field], "an ablation is not Table 1"


def test_the_ablations_of_one_entry_are_drawn_apart():
    from benchmarks.report.plots import algo_style

    labels = list(ablation_labels())  # as a report lists them: consecutive rows
    styles = [algo_style(label, index) for index, label in enumerate(labels, start=6)]
    assert len({style.colour for style in styles}) == 1  # PODQN's colour throughout
    assert len({str(style.dashes) for style in styles}) == len(labels)


def test_make_ablate_trains_every_variant_and_reports_only_those_rows():
    run = make_dry_run("ablate", "SCENARIO=unknown")
    assert run.returncode == 0, run.stderr
    commands = dry_run_commands(run)
    train = [c for c in commands if "benchmarks.train" in c]
    for command in train:
        for part in ("-m ", "env=unknown", "env.n_uavs=5,4,3", "'seeds=[0,1,2,3,4]'",
                     "budget=default", "out_dir=results/grids",
                     "hydra/launcher=joblib hydra.launcher.n_jobs=2"):  # fmt: skip
            assert part in command, (part, command)
    variants = [c.split("algo=podqn", 1)[1].strip() for c in train if "algo=podqn " in c]
    assert variants == list(ablation_overrides())
    assert any("algo=podqn,random," in c and "oracle" in c for c in train)
    report = next(c for c in commands if "benchmarks.report" in c)
    assert "results/grids/default" in report and "--out results/ablations/unknown" in report
    rows, focus = report.split("--algos", 1)[1].split("--focus", 1)
    assert [r for r in rows.split() if r.startswith("podqn")] == list(ablation_labels())
    assert focus.split() == ["podqn"]  # P(PODQN > variant)


HPARAMS_ROWS = {
    "ablate": 1 + len(ABLATIONS),
    "ablate-memory": 2,
    "ablate-tuned": 1,
    "results-long": 1,
}
"""How many PODQN rows of each target take ABLATION_HPARAMS (ablate-tuned's tuned row is
an hparams choice itself; results-long's PODQN row is a long learner's)."""


@pytest.mark.parametrize("target", sorted(HPARAMS_ROWS))
def test_an_hparams_choice_goes_on_the_podqn_rows_and_only_there(target):
    """After PODQN adopts a scenario's values, its committed ablations are the
    `,hparams=search` rows (benchmarks/rehome.py): ABLATION_HPARAMS=search trains (here:
    skips) and reports those, the anchors unchanged. Each label the report asks for is
    the folder its training command writes."""
    run = make_dry_run(target, "SCENARIO=unknown", "ABLATION_HPARAMS=search", *registry_lists())
    assert run.returncode == 0, run.stderr
    commands = dry_run_commands(run)
    train = [c for c in commands if "benchmarks.train" in c]
    chosen = [c for c in train if c.endswith(" hparams=search")]
    assert len(chosen) == HPARAMS_ROWS[target], chosen
    assert all("algo=podqn " in c for c in chosen)
    assert not any("hparams=search" in c for c in train if c not in chosen)
    assert any("oracle" in c for c in train if c not in chosen)  # the anchors, unchanged
    written = [
        f"podqn{folder_variant(c.split('algo=podqn ', 1)[1].split(), 'algo')}" for c in chosen
    ]
    report = next(c for c in commands if "benchmarks.report" in c)
    rows = report.split("--algos", 1)[1].split("--focus", 1)[0].split()
    assert set(written) <= set(rows) and rows[: len(NON_LEARNERS)] == list(NON_LEARNERS)
    # P(improvement) is of a row the grid holds: the default `podqn`, without runs once
    # PODQN adopts the scenario's values, once dropped the section from aggregate.md
    (focus,) = report.split("--focus", 1)[1].split()
    assert focus in rows
    if target == "ablate":
        assert [row for row in rows if row.startswith("podqn")] == written
        assert written[0] == focus == "podqn@hparams=search"
    if target == "ablate-memory":
        assert focus == "podqn@algo.front_end=linear,hparams=search"


@pytest.mark.parametrize("arguments", [(), ("SCENARIO=nowhere",)])
def test_make_ablate_without_a_known_scenario_stops_with_usage(arguments):
    run = make_dry_run("ablate", *arguments)
    assert run.returncode == 2 and "usage: make ablate SCENARIO=" in run.stderr
    assert "benchmarks.train" not in run.stdout


def test_make_results_apf_trains_without_the_field_and_reports_both_scenarios():
    """The potential-field comparison: the same entries with `env.apf=false`, whose runs
    land in the scenario folder the report is then pointed at beside `search`."""
    run = make_dry_run("results-apf", *registry_lists())
    assert run.returncode == 0, run.stderr
    commands = dry_run_commands(run)
    (train,) = [c for c in commands if "benchmarks.train" in c]
    for part in ("env=search", "env.apf=false", "'seeds=[0,1,2,3,4]'", "out_dir=results/grids"):
        assert part in train, (part, train)
    trained = train.split(" algo=", 1)[1].split()[0].split(",")
    assert sorted(trained) == sorted([*NON_LEARNERS, "podqn"])
    (report,) = [c for c in commands if "benchmarks.report" in c]
    folder = "search" + folder_variant(["env.apf=false"], "env")
    assert f"--scenarios search {folder} " in report and "--out results/apf" in report
    assert sorted(report.split("--algos", 1)[1].split()) == sorted([*NON_LEARNERS, "podqn"])


class PairGrid(NamedTuple):
    command: str  # the second row's overrides in the make recipe
    rendered: list[str]  # the same, as the sweeper renders them into its folder name
    label: str  # its row and folder
    focus: str  # the report's focus


PAIR_GRIDS = {
    "ablate-memory": PairGrid(
        "algo.front_end=linear algo.recurrent=false",
        ["algo.front_end=linear", "algo.recurrent=False"],
        "podqn@algo.front_end=linear,algo.recurrent=false",
        "podqn@algo.front_end=linear",
    ),
    "ablate-tuned": PairGrid(
        "hparams=front_end-linear",
        ["hparams=front_end-linear"],
        "podqn@hparams=front_end-linear",
        "podqn@hparams=front_end-linear",
    ),
}


@pytest.mark.parametrize("target", sorted(PAIR_GRIDS))
def test_make_pair_grids_train_the_linear_variant_and_a_second_row_and_report_both(target):
    """ablate-memory drops the GRU from the linear-front-end variant, ablate-tuned gives
    it its confirmed values: each trains the untuned variant and the second row on seeds
    0-4 and reports the pair."""
    grid = PAIR_GRIDS[target]
    run = make_dry_run(target, "SCENARIO=unknown", *registry_lists())
    assert run.returncode == 0, run.stderr
    commands = dry_run_commands(run)
    train = [c for c in commands if "benchmarks.train" in c]
    assert all("env=unknown" in c and "'seeds=[0,1,2,3,4]'" in c for c in train), train
    variants = [c.split("algo=podqn", 1)[1].strip() for c in train if "algo=podqn " in c]
    assert variants == ["algo.front_end=linear", grid.command]
    (report,) = [c for c in commands if "benchmarks.report" in c]
    assert f"--out results/ablations/unknown-{target.removeprefix('ablate-')}" in report
    assert report.endswith(f"--focus {grid.focus}")
    rows = report.split("--algos", 1)[1].split("--focus", 1)[0].split()
    assert rows == [*NON_LEARNERS, "podqn@algo.front_end=linear", grid.label]
    # The label the report asks for is the folder the training writes.
    assert f"podqn{folder_variant(grid.rendered, 'algo')}" == grid.label


def test_the_tuned_choice_composes_the_variant_with_its_confirmed_values():
    algo = compose_config("algo=podqn", "hparams=front_end-linear", "env=unknown").algo
    assert algo.front_end == "linear"
    adopted = yaml.safe_load(
        (CONF_DIR / "hparams_by_scenario" / "front_end-linear_unknown_podqn.yaml").read_text()
    )
    assert {key: getattr(algo, key) for key in adopted} == pytest.approx(adopted)


def test_make_ablate_tuned_refuses_a_scenario_without_confirmed_values():
    """On `search` the choice has no values of its own, so it would retrain the untuned
    variant under another folder name."""
    run = make_dry_run("ablate-tuned", "SCENARIO=search")
    assert run.returncode == 2 and "usage: make ablate-tuned SCENARIO=<unknown>" in run.stderr


def test_make_ablate_memory_without_a_known_scenario_stops_with_usage():
    run = make_dry_run("ablate-memory", "SCENARIO=nowhere")
    assert run.returncode == 2 and "usage: make ablate-memory SCENARIO=" in run.stderr
