"""Confirmation before adoption: a finished study's best trials and the incumbent retrain
on fresh seeds, the highest confirmed mean wins, and only a winning trial is adopted."""

from __future__ import annotations

import optuna
import pandas as pd
import pytest
import yaml
from hydra.core.override_parser.overrides_parser import OverridesParser

from benchmarks import confirm, tune
from benchmarks.tune_identity import trial_identity
from tests.conftest import compose_config, scenario_without_adopted_values

SMOKE = ["budget=smoke", "budget.total_frames=800"]
SCRATCH = scenario_without_adopted_values()  # adoption goes to a scratch search path
LR = optuna.distributions.LogUniformDistribution(1e-4, 5e-3)


def _study(out, values, planned):
    """A study file as a sweep leaves it, without training: trials of given values."""
    out.mkdir(parents=True, exist_ok=True)
    tune._record(out, "dqn", "wide", planned, trial_identity("dqn", SCRATCH, "wide", SMOKE))
    study = optuna.load_study(study_name="dqn", storage=tune.storage_url(out, "dqn"))
    for value in values:
        study.tell(study.ask({"algo.lr": LR}), value)
    return study


def test_candidates_are_the_incumbent_then_the_best_trials_best_first(tmp_path):
    study = _study(tmp_path, [9.0, 12.5, 11.0, 12.5], planned=4)
    rows = confirm.candidates(study, top=3)
    assert [row["label"] for row in rows] == ["incumbent", "trial1", "trial3", "trial2"]
    assert rows[0]["values"] == {} and rows[1]["study_value"] == 12.5
    assert rows[1]["values"] == {"lr": study.trials[1].params["algo.lr"]}


def test_an_unfinished_study_is_not_confirmed(tmp_path):
    _study(tmp_path / "unknown", [9.0, 10.0], planned=24)
    with pytest.raises(SystemExit, match="2 of 24 trials"):
        confirm.confirm("dqn", "unknown", 1, tmp_path / "unknown", tmp_path / "export", [])


def test_a_variant_studys_folder_is_one_hydra_override(tmp_path):
    """A variant study's confirmation folder holds `=`; unquoted, Hydra refused the whole
    command (`mismatched input '='`) and the variant could not be confirmed."""
    folder = tmp_path / "confirm" / "podqn@front_end=linear" / "incumbent"
    values = {"lr": 3e-3, "target_update": "soft"}
    command = confirm.train_command("podqn", "unknown", folder, values, ["algo.front_end=linear"])
    assert command[1:5] == ["-m", "benchmarks.train", "--config-name", "tune"]
    parsed = OverridesParser.create().parse_overrides(command[5:])
    given = {override.get_key_element(): override.value() for override in parsed}
    assert given["out_dir"] == str(folder)
    assert given["algo.lr"] == 3e-3 and given["algo.target_update"] == "soft"
    assert given["algo.front_end"] == "linear"


@pytest.mark.xdist_group("sweep")
def test_confirmation_trains_fresh_seeds_resumes_and_adopts_only_a_winner(tmp_path):
    runs, export = tmp_path / "runs", tmp_path / "results"
    study = _study(runs / SCRATCH, [8.0, 11.0], planned=2)
    argv = ["dqn", "--scenario", SCRATCH, "--top", "1", "--out", str(runs)]
    assert confirm.main([*argv, "--export", str(export), *SMOKE]) == 0
    document = yaml.safe_load((export / SCRATCH / "dqn_confirm.yaml").read_text())
    assert [row["label"] for row in document["candidates"]] == ["incumbent", "trial1"]
    # The incumbent's values are what the scenario composes (recorded by its run).
    assert document["candidates"][0]["values"] == {
        "lr": compose_config("algo=dqn", f"env={SCRATCH}").algo.lr
    }
    assert document["protocol"] == {
        "budget": "smoke", "total_frames": 800, "n_uavs": 3,
        "eps_anneal_frames": compose_config("budget=smoke").budget.eps_anneal_frames,
    }  # fmt: skip
    table = pd.read_csv(export / SCRATCH / "dqn_confirm.csv")
    assert sorted(table["seed"].unique()) == list(confirm.CONFIRM_SEEDS)
    assert table.groupby("candidate").size().to_dict() == {"incumbent": 3, "trial1": 3}
    means = table.groupby("candidate")["score"].mean()
    for row in document["candidates"]:
        assert row["confirm_mean"] == pytest.approx(means[row["label"]])
        assert set(row["confirm_scores"]) == set(confirm.CONFIRM_SEEDS)
    winner = "trial1" if means["trial1"] > means["incumbent"] else "incumbent"
    assert (document["winner"], document["adopt"]) == (winner, winner == "trial1")
    assert document["adopted"] is False  # without --adopt the verdict lands unapplied
    # Each candidate trained its own folder with its own values; the trial's lr is the study's.
    trial_runs = list((runs / SCRATCH / "confirm" / "dqn" / "trial1").glob("**/seed201"))
    assert len(trial_runs) == 1
    recorded = yaml.safe_load((trial_runs[0] / "config.yaml").read_text())
    assert recorded["algo"]["lr"] == pytest.approx(study.trials[1].params["algo.lr"])
    # A second call retrains nothing: the finished seeds are skipped.
    summary = trial_runs[0] / "summary.json"
    before = summary.stat().st_mtime_ns
    assert confirm.main([*argv, "--export", str(export), *SMOKE]) == 0
    assert summary.stat().st_mtime_ns == before
    # --committed reads the exported verdict and trains nothing, even without run folders.
    assert confirm.main(["dqn", "--scenario", SCRATCH, "--committed", "--out",
                         str(tmp_path / "elsewhere"), "--export", str(export), *SMOKE]) == 0  # fmt: skip
    assert not (tmp_path / "elsewhere").exists()
    with pytest.raises(SystemExit, match="no confirmation"):
        confirm.main([*argv, "--committed", "--export", str(tmp_path / "none"), *SMOKE])
    # Applying a won verdict writes its values and marks the exported verdict adopted.
    won = {**document, "winner": "trial1", "adopt": True}
    confirm.write_verdict(won, export / SCRATCH)
    (tmp_path / "grids").mkdir()  # a grid without cells of dqn on SCRATCH: nothing moves
    applied = confirm.apply_verdict(
        confirm.committed_verdict(export / SCRATCH, "dqn"), export / SCRATCH,
        tmp_path / "applied" / "hparams_by_scenario", grids=tmp_path / "grids",
    )  # fmt: skip
    assert applied is not None and applied.is_file()
    assert yaml.safe_load((export / SCRATCH / "dqn_confirm.yaml").read_text())["adopted"]
    # Adoption writes the winner's values, or nothing when the incumbent won.
    for forced in ("trial1", "incumbent"):
        decided = {**document, "winner": forced, "adopt": forced != "incumbent"}
        written = confirm.adopt_confirmed(decided, tmp_path / forced / "hparams_by_scenario")
        if forced == "incumbent":
            assert written is None
            continue
        assert "confirmed on fresh\n# seeds at" in written.read_text()
        algo = compose_config(
            f"hydra.searchpath=[file://{tmp_path / forced}]", "algo=dqn", f"env={SCRATCH}"
        ).algo
        assert algo.lr == pytest.approx(study.trials[1].params["algo.lr"])
