"""Which keys make a run what it is: diffs, fingerprints, folder variants."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.override_parser.overrides_parser import OverridesParser

from conf.run_identity import canonical_label, config_differences, fingerprint, folder_variant

RESULTS = Path(__file__).resolve().parents[1] / "results"

BASE = {
    "seed": 0,
    "progress": True,
    "threads": 0,
    "device": "cpu",
    "logger": {"name": "csv"},
    "env": {"name": "paper", "n_uavs": 3, "sensor_range": 7.5},
    "algo": {"name": "dqn", "lr": 1e-4, "hidden_sizes": [64, 64]},
    "budget": {"name": "smoke", "total_frames": 1600, "checkpoint_every": 0},
}


def changed(**sections):
    config = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    for dotted, value in sections.items():
        section, _, key = dotted.partition("__")
        if key:
            config[section][key] = value
        else:
            config[section] = value
    return config


def test_presentation_keys_and_labels_are_not_differences():
    other = changed(progress=False, threads=2, device="cuda", logger={"name": "wandb"})
    other["budget"]["checkpoint_every"] = 800
    other["env"]["name"] = "renamed"
    assert config_differences(BASE, other) == []
    assert fingerprint(BASE) == fingerprint(other)


def test_result_keys_are_listed_with_both_values():
    other = changed(algo__lr=5e-3, algo__hidden_sizes=[32])
    assert config_differences(BASE, other) == [
        ("algo.hidden_sizes", [64, 64], [32]),
        ("algo.lr", 1e-4, 5e-3),
    ]
    extra = changed(algo={"name": "qmix", "lr": 1e-4, "mixing_embed": 32})
    keys = [key for key, _, _ in config_differences(BASE, extra)]
    assert keys == ["algo.hidden_sizes", "algo.mixing_embed", "algo.name"]


def test_fingerprint_ignores_the_seed_only():
    assert fingerprint(changed(seed=3)) == fingerprint(BASE)
    assert fingerprint(changed(env__sensor_range=5.0)) != fingerprint(BASE)
    assert len(fingerprint(BASE)) == 12


@pytest.mark.parametrize(
    ("overrides", "group", "expected"),
    [
        (["algo=dqn", "seed=1", "env=search", "env.n_uavs=4"], "algo", ""),
        (["algo=dqn", "algo.lr=0.001", "budget.total_frames=800"], "algo", "@algo.lr=0.001"),
        (["algo.lr=0.001", "budget.total_frames=800"], "budget", "@budget.total_frames=800"),
        (["env.sensor_range=5", "env.n_uavs=4", "progress=false"], "env", "@env.sensor_range=5"),
        (["threads=1", "logger=wandb", "device=cuda", "out_dir=x", "overwrite=true"], "algo", ""),
        (["+hparams=paper", "algo.tau=0.1"], "algo", "@+hparams=paper,algo.tau=0.1"),
        (["env.targets_file=/data/t.csv"], "env", "@env.targets_file=_data_t.csv"),
    ],
)
def test_folder_variant_carries_each_sections_overrides(overrides, group, expected):
    assert folder_variant(overrides, group) == expected


@pytest.mark.parametrize(
    "typed",
    ["algo.recurrent=false", "algo.double=False", "algo.lr=1e-3", "hparams=paper", "algo.tau=5e-2"],
)
def test_a_single_run_and_a_multirun_job_name_one_folder(typed):
    """The sweeper re-renders a job's overrides (false -> False, 1e-3 -> 0.001); a single
    run keeps them as typed. Both must land in one folder, which a report finds by label."""
    parsed = OverridesParser.create().parse_overrides([typed])
    (launched,) = BasicSweeper.split_arguments(parsed, max_batch_size=None)[0][0]
    assert folder_variant([typed], "algo") == folder_variant([launched], "algo")
    label = f"podqn{folder_variant([typed], 'algo')}"
    assert canonical_label(f"podqn@{launched}") == canonical_label(f"podqn@{typed}") == label


def test_long_variants_stay_short_and_distinct():
    first = folder_variant([f"algo.hidden_sizes=[{','.join(['256'] * 40)}]"], "algo")
    second = folder_variant([f"algo.hidden_sizes=[{','.join(['256'] * 41)}]"], "algo")
    assert len(first) <= 97 and first != second


def test_unknown_variant_group_fails():
    with pytest.raises(ValueError, match="variant group must be one of"):
        folder_variant([], "hydra")


def test_compile_env_at_its_default_is_the_same_experiment_as_an_older_config():
    """Configs recorded before `compile_env` existed lack it: false equals absent, true
    (a compiled env's floats differ in the last bits) is another experiment."""
    assert config_differences(BASE, changed(compile_env=False)) == []
    assert fingerprint(changed(compile_env=False)) == fingerprint(BASE)
    assert config_differences(BASE, changed(compile_env=True)) == [
        ("compile_env", "<absent>", True)
    ]
    assert config_differences(changed(compile_env=False), changed(compile_env=True)) == [
        ("compile_env", "<absent>", True)
    ]
    assert fingerprint(changed(compile_env=True)) != fingerprint(BASE)


def test_committed_runs_keep_their_fingerprint_under_todays_config():
    """Every committed run folder: its recorded fingerprint is what its config.yaml gives,
    with and without today's default `compile_env: false` spelled out, and the config
    composed today for it reports no difference from the recorded one on that key."""
    summaries = sorted(RESULTS.rglob("summary.json"))
    assert summaries, "no committed runs under results/"
    for summary in summaries:
        recorded = yaml.safe_load((summary.parent / "config.yaml").read_text())
        expected = json.loads(summary.read_text())["fingerprint"]
        assert fingerprint(recorded) == expected, summary
        if "compile_env" not in recorded:  # recorded before the key existed
            assert fingerprint({**recorded, "compile_env": False}) == expected, summary
            assert config_differences(recorded, {**recorded, "compile_env": False}) == []
