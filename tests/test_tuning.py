"""Tuning: the paper's settings one override away, and a resumable Optuna study."""

from __future__ import annotations

import warnings

import optuna
import pandas as pd
import pytest
import yaml

from algos.registry import ALGORITHMS, LEARNERS, Q_LEARNERS
from benchmarks import tune
from benchmarks import tune_requeue as requeue
from tests.conftest import compose_config, scenario_without_adopted_values

SCRATCH = scenario_without_adopted_values()
"""Where tests adopt into a scratch search path (no committed defaults file to win)."""

TABLE_1 = {
    "lr": 1e-4,
    "gamma": 0.99,
    "grad_clip": 10.0,
    "batch_episodes": 32,
    "buffer_episodes": 3000,
    "eps_init": 1.0,
    "eps_min": 0.05,
}


@pytest.mark.parametrize("name", Q_LEARNERS)  # Table 1 fixes no PPO values
def test_hparams_paper_gives_every_learner_table_1(name):
    algo = compose_config(f"algo={name}", "hparams=paper").algo
    assert {key: getattr(algo, key) for key in TABLE_1} == TABLE_1
    expected_rule = "soft" if name == "podqn" else "hard"  # Eq. 26 for PODQN, v1's for the rest
    assert algo.target_update == expected_rule


@pytest.mark.parametrize("name", [n for n, cls in ALGORITHMS.items() if not cls.learns])
def test_hparams_paper_leaves_non_learners_alone(name):
    assert (
        compose_config(f"algo={name}", "hparams=paper").algo == compose_config(f"algo={name}").algo
    )


COMMITTED_STUDIES = sorted((tune.ROOT / "results" / "tuning").glob("*/*_best.yaml"))


# The on-policy learners' studies are not yet run (README "On-policy learners").
@pytest.mark.parametrize("name", Q_LEARNERS)
def test_every_learner_has_a_committed_search_study(name):
    best = yaml.safe_load(
        (tune.ROOT / "results" / "tuning" / "search" / f"{name}_best.yaml").read_text()
    )
    assert (best["algo"], best["scenario"], best["space"]) == (name, "search", "narrow")
    assert best["trials_complete"] == 16


@pytest.mark.parametrize(
    "path", COMMITTED_STUDIES, ids=[f"{p.parent.name}/{p.stem}" for p in COMMITTED_STUDIES]
)
def test_a_learners_defaults_on_a_scenario_are_its_committed_studys_values(path):
    """conf/algo/<name>.yaml holds search's best values (SPEC §7). Another scenario's study
    changes its defaults only through a confirmation its trial won (benchmarks.confirm):
    then conf/hparams_by_scenario/ holds that trial's values, picked by the env preset
    (SPEC §9); otherwise the scenario composes search's values."""
    best = yaml.safe_load(path.read_text())
    algo, scenario, study = best["algo"], best["scenario"], best["study"]
    # A variant's adopted values are its own `hparams` choice (tune.adopt_variant).
    choice = [] if study == algo else [f"hparams={tune.variant_choice(study)}"]
    verdict = path.with_name(f"{study}_confirm.yaml")
    if choice and not (verdict.is_file() and yaml.safe_load(verdict.read_text())["adopted"]):
        pytest.skip(f"{study} is a variant without adopted values")
    composed = compose_config(f"algo={algo}", f"env={scenario}", *choice).algo
    if scenario == "search":
        assert {key: getattr(composed, key) for key in best["values"]} == best["values"]
        return
    decision = yaml.safe_load(verdict.read_text()) if verdict.is_file() else {"adopted": False}
    if not decision["adopted"]:  # never won, or won and not applied yet (its grid retrains)
        assert composed == compose_config(f"algo={algo}", f"env={scenario}", "hparams=search").algo
        return
    (winner,) = [row for row in decision["candidates"] if row["label"] == decision["winner"]]
    assert {key: getattr(composed, key) for key in winner["values"]} == winner["values"]


def test_every_scenario_defaults_file_comes_from_a_confirmation_its_trial_won():
    for scenario, algo in tune.adopted_defaults():
        path = tune.defaults_file(scenario, algo)
        verdict = tune.ROOT / "results" / "tuning" / scenario / f"{algo}_confirm.yaml"
        assert verdict.is_file(), f"{path.name} has no confirmation {verdict}"
        decision = yaml.safe_load(verdict.read_text())
        assert decision["adopt"], f"{verdict} kept the incumbent"
        assert decision["adopted"], f"{verdict} is not marked adopted (confirm --adopt marks it)"
    for path in (tune.ROOT / "results" / "tuning").glob("*/*_confirm.yaml"):
        decision = yaml.safe_load(path.read_text())
        assert decision["adopt"] or not decision["adopted"], f"{path}: adopted a kept incumbent"
    # A variant's files: one per confirmation a variant's trial won, none other.
    won = {
        f"{tune.variant_choice(d['study'])}_{d['scenario']}_{d['algo']}.yaml"
        for path in (tune.ROOT / "results" / "tuning").glob("*/*@*_confirm.yaml")
        if (d := yaml.safe_load(path.read_text()))["adopted"]
    }
    variant_files = {p.name for p in tune.DEFAULTS_DIR.glob("*.yaml")} - {
        tune.defaults_file(s, a).name for s, a in tune.adopted_defaults()
    }
    assert variant_files == won


def _scenario_defaults(tmp_path, *overrides):
    """Compose with a scenario defaults file for dqn on SCRATCH in an extra search path."""
    folder = tmp_path / "hparams_by_scenario"
    folder.mkdir(exist_ok=True)
    (folder / f"tuned_{SCRATCH}_dqn.yaml").write_text(
        "# @package algo\nlr: 0.0042\nbatch_episodes: 16\n"
    )
    return compose_config(f"hydra.searchpath=[file://{tmp_path}]", "algo=dqn", *overrides).algo


def test_the_env_preset_picks_its_scenarios_tuned_values(tmp_path):
    search_tuned = compose_config("algo=dqn", f"env={SCRATCH}").algo
    picked = _scenario_defaults(tmp_path, f"env={SCRATCH}")
    assert (picked.lr, picked.batch_episodes) == (0.0042, 16)
    assert picked.gamma == search_tuned.gamma  # the file's other fields stay search's
    assert _scenario_defaults(tmp_path, "env=search").lr == search_tuned.lr
    assert _scenario_defaults(tmp_path, f"env={SCRATCH}", "hparams=search") == search_tuned
    assert _scenario_defaults(tmp_path, f"env={SCRATCH}", "hparams=paper").lr == TABLE_1["lr"]
    assert _scenario_defaults(tmp_path, f"env={SCRATCH}", "algo.lr=0.001").lr == 0.001


def test_a_variant_is_a_study_of_its_own():
    assert tune.study_name("podqn", ["budget=smoke"]) == "podqn"
    overrides = ["algo.recurrent=false", "algo.front_end=linear", "env.n_uavs=4"]
    assert tune.study_name("podqn", overrides) == "podqn@front_end=linear,recurrent=false"


def test_an_explicit_override_beats_hparams_paper():
    assert compose_config("algo=dqn", "hparams=paper", "algo.lr=0.003").algo.lr == 0.003


def test_tuning_config_composes_for_every_learner():
    for name in LEARNERS:
        cfg = compose_config(f"algo={name}", typed=False)
        assert cfg.algo.name == name
    from hydra import compose, initialize_config_dir

    from tests.conftest import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("tune", overrides=["algo=qmix"], return_hydra_config=True)
    assert cfg.env.name == "search" and cfg.budget.name == "tune"
    assert list(cfg.seeds) == [100, 101] and cfg.seed == 100  # disjoint from seeds 0-4
    wide = cfg.hydra.sweeper.params
    assert wide["algo.updates_per_episode"] == "choice(0.5, 1, 2, 4, 8, 16)"
    assert wide["algo.lr"] == "tag(log, interval(1e-4, 5e-3))"
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        narrow = compose("tune", overrides=["tune_space=narrow"], return_hydra_config=True)
    assert set(narrow.hydra.sweeper.params) == set(wide)


@pytest.mark.xdist_group("sweep")
def test_a_study_resumes_to_its_trial_count_exports_and_adopts(tmp_path, capsys):
    out, export = tmp_path / "tuning", tmp_path / "export"
    arguments = ["dqn", "--jobs", "1", "--out", str(out), "--export", str(export)]
    arguments += ["--scenario", SCRATCH, "--space", "narrow"]
    smoke = ["budget=smoke", "budget.total_frames=800"]
    assert tune.main([*arguments, "--trials", "2", *smoke]) == 0
    assert tune.finished_trials(out / SCRATCH, "dqn") == 2
    resume = ["--resume", "dqn"]  # the study is exported: only --resume extends it
    assert tune.main([*arguments, "--trials", "2", *resume, *smoke]) == 0  # nothing left to run
    assert tune.finished_trials(out / SCRATCH, "dqn") == 2
    assert tune.main([*arguments, "--trials", "3", *resume, *smoke]) == 0  # one more
    trials = pd.read_csv(export / SCRATCH / "dqn_trials.csv")
    assert len(trials) == 3 and set(trials["state"]) == {"COMPLETE"}
    assert trials["value"].between(0, 15).all()
    best = yaml.safe_load((export / SCRATCH / "dqn_best.yaml").read_text())
    assert best["best_value"] == pytest.approx(trials["value"].max())
    assert set(best["values"]) >= {"lr", "updates_per_episode", "batch_episodes", "target_update"}
    assert (best["scenario"], best["space"]) == (SCRATCH, "narrow")
    assert (best["trials_planned"], best["trials_complete"]) == (3, 3)
    assert tune.finished_trials(export / SCRATCH, "dqn") == 3  # the export holds the study
    assert best["distributions"]["updates_per_episode"] == {"choices": [0.5, 1, 2, 4, 8]}
    # Each trial trained both tuning seeds in its own folder, on the scenario asked for.
    assert len(list(out.glob(f"{SCRATCH}/smoke@*/{SCRATCH}/dqn@*/n3/seed100/summary.json"))) == 3
    assert len(list(out.glob(f"{SCRATCH}/smoke@*/{SCRATCH}/dqn@*/n3/seed101/summary.json"))) == 3
    # A study keeps its space: continuing it with another is refused before any trial.
    capsys.readouterr()
    assert tune.main([*arguments[:-1], "wide", "--trials", "4", *resume, *smoke]) == 2
    assert "space.name: study 'narrow', asked 'wide'" in capsys.readouterr().err
    assert tune.finished_trials(out / SCRATCH, "dqn") == 3
    # Adopted, the best values are what the scenario composes for dqn.
    written = tune.adopt(best, tmp_path / "conf" / "hparams_by_scenario")
    assert written.name == f"tuned_{SCRATCH}_dqn.yaml"
    algo = compose_config(
        f"hydra.searchpath=[file://{tmp_path / 'conf'}]", "algo=dqn", f"env={SCRATCH}"
    ).algo
    assert {key: getattr(algo, key) for key in best["values"]} == best["values"]


@pytest.mark.xdist_group("sweep")
def test_a_trial_a_dead_sweep_left_running_is_retried_with_its_values(tmp_path):
    """The session ended mid-trial: the trial stays RUNNING in the study file. The next
    `tune` marks it interrupted (not a trial: not counted, not in the cost) and runs its
    values first, in the run folders the dead trial trained in."""
    out, export = tmp_path / "tuning", tmp_path / "export"
    arguments = ["dqn", "--jobs", "1", "--out", str(out), "--export", str(export)]
    arguments += ["--scenario", SCRATCH, "--space", "narrow", "budget=smoke"]
    arguments += ["budget.total_frames=800"]
    assert tune.main([*arguments, "--trials", "1"]) == 0
    study = tune.load_study(out / SCRATCH, "dqn")
    # What a killed sweep leaves: a RUNNING trial of values the space can draw (trial 0's,
    # another lr; the conditional target-update parameters must match the sweeper's).
    first = study.trials[0]
    lr = first.distributions["algo.lr"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study.enqueue_trial({**first.params, "algo.lr": (lr.low * lr.high) ** 0.5})
    dead = study.ask(first.distributions)
    assert dead.params["algo.lr"] != first.params["algo.lr"]
    assert tune.finished(study) == 1
    assert tune.main([*arguments, "--trials", "2", "--resume", "dqn"]) == 0
    study = tune.load_study(out / SCRATCH, "dqn")
    states = [t.state.name for t in study.trials]
    assert states == ["COMPLETE", "FAIL", "COMPLETE"]
    assert requeue.interrupted(study) == {dead.number} and tune.finished(study) == 2
    assert study.trials[2].params == dead.params
    trials = pd.read_csv(export / SCRATCH / "dqn_trials.csv")
    assert trials["interrupted"].tolist() == [False, True, False]
    best = yaml.safe_load((export / SCRATCH / "dqn_best.yaml").read_text())
    assert (best["trials_complete"], best["trials_failed"], best["trials_interrupted"]) == (2, 0, 1)
    assert tune.main([*arguments, "--trials", "2", "--resume", "dqn"]) == 0  # nothing left
    assert len(tune.load_study(out / SCRATCH, "dqn").trials) == 3


def test_requeue_marks_running_trials_interrupted_and_enqueues_their_values(tmp_path):
    study = _dummy_study(tmp_path, "dqn", [9.0])
    space = {"algo.lr": optuna.distributions.LogUniformDistribution(1e-4, 5e-3)}
    dead = study.ask(space)
    assert requeue.requeue_interrupted(study) == [dead.number]
    assert study.trials[dead.number].state == optuna.trial.TrialState.FAIL
    assert study.trials[-1].state == optuna.trial.TrialState.WAITING
    assert tune.finished(study) == 1 and requeue.requeue_interrupted(study) == []
    retry = study.ask()
    assert retry.suggest_float("algo.lr", 1e-4, 5e-3, log=True) == dead.params["algo.lr"]


def test_a_second_tune_of_a_running_study_is_refused(tmp_path):
    """Its requeue would take the first sweep's live trial for a dead one."""
    out = tmp_path / "runs" / "unknown"
    _dummy_study(out, "dqn", [9.0])
    argv = ["dqn", "--scenario", "unknown", "--out", str(tmp_path / "runs"), "--trials", "3"]
    with requeue.study_lock(out, "dqn"), pytest.raises(SystemExit, match="another benchmarks"):
        tune.main([*argv, "--export", str(tmp_path / "export")])
    assert tune.finished_trials(out, "dqn") == 1


def test_adopt_refuses_an_unconfirmed_variant_and_search():
    document = {"algo": "podqn", "study": "podqn@front_end=linear", "scenario": "unknown"}
    with pytest.raises(SystemExit, match="a variant adopts confirmed values only"):
        tune.adopt(document)
    with pytest.raises(SystemExit, match="conf/algo"):
        tune.adopt({**document, "study": "podqn", "scenario": "search"})


def test_a_confirmed_variant_becomes_an_hparams_choice_and_leaves_its_learner_alone(tmp_path):
    """A variant's confirmed values run as `hparams=<choice>`: its fixed fields and, on the
    scenario it was tuned on, its values; search's values elsewhere; PODQN itself unchanged."""
    study = "podqn@front_end=linear,recurrent=false"
    assert tune.variant_choice(study) == "front_end-linear+recurrent-false"
    values = {"lr": 0.0042, "updates_per_episode": 16, "tau": 0.0056}
    document = {
        "algo": "podqn", "study": study, "scenario": SCRATCH, "best_value": 12.3,
        "best_trial": 21, "confirm_mean": 11.48, "values": values,
    }  # fmt: skip
    written = tune.adopt(document, tmp_path / "hparams_by_scenario")
    assert written.name == f"front_end-linear+recurrent-false_{SCRATCH}_podqn.yaml"
    assert (tmp_path / "hparams" / "front_end-linear+recurrent-false.yaml").is_file()

    def podqn(*overrides):
        search_path = f"hydra.searchpath=[file://{tmp_path}]"
        return compose_config(search_path, "algo=podqn", *overrides).algo

    tuned = podqn(f"env={SCRATCH}", "hparams=front_end-linear+recurrent-false")
    assert (tuned.front_end, tuned.recurrent) == ("linear", False)
    assert {key: getattr(tuned, key) for key in values} == values
    untuned = podqn("env=search", "hparams=front_end-linear+recurrent-false")
    assert untuned == podqn("env=search", "algo.front_end=linear", "algo.recurrent=false")
    assert podqn(f"env={SCRATCH}") == podqn(f"env={SCRATCH}", "hparams=search")  # PODQN's own
    assert tuned == podqn(f"env={SCRATCH}", "algo.front_end=linear", "algo.recurrent=false",
                          *(f"algo.{key}={value}" for key, value in values.items()))  # fmt: skip


def _dummy_study(out, name, values, space="wide", planned=24):
    """A study file as a sweep leaves it, without training: trials with given values."""
    out.mkdir(parents=True, exist_ok=True)
    tune._record(out, name, space, planned)
    study = optuna.load_study(study_name=name, storage=tune.storage_url(out, name))
    for value in values:
        trial = study.ask({"algo.lr": optuna.distributions.LogUniformDistribution(1e-4, 5e-3)})
        study.tell(trial, value)
    return study


def test_a_snapshot_exports_an_unfinished_study_that_a_fresh_clone_continues(tmp_path):
    """`--snapshot` copies the study file and its trials CSV but no best values (the study
    is short of its trials); a clone with no study of its own starts from that copy,
    so it resumes at the exported trial count instead of starting a study over."""
    out, export = tmp_path / "runs" / "unknown", tmp_path / "results" / "unknown"
    _dummy_study(out, "dqn", [9.0, 11.5])
    argv = ["dqn", "--scenario", "unknown", "--out", str(tmp_path / "runs")]
    assert tune.main([*argv, "--export", str(tmp_path / "results"), "--snapshot"]) == 0
    assert not (export / "dqn_best.yaml").exists()
    trials = pd.read_csv(export / "dqn_trials.csv")
    assert trials["value"].tolist() == [9.0, 11.5]
    assert (
        optuna.load_study(study_name="dqn", storage=tune.storage_url(export, "dqn")).user_attrs[
            "trials_planned"
        ]
        == 24
    )

    clone = tmp_path / "clone" / "unknown"
    assert tune.restore_committed(clone, "dqn", export)
    assert tune.finished_trials(clone, "dqn") == 2
    assert tune.study_space(clone, "dqn") == "wide"
    assert not tune.restore_committed(clone, "dqn", export)  # its own study is kept


def test_a_committed_study_refuses_a_fresh_study_in_another_space(tmp_path, capsys):
    """A clone asking for the `wide` space where the committed study searched `narrow`
    is told to continue it or to use other folders, before any trial and before the
    committed study's files could be overwritten; with --resume too (another space is
    another experiment)."""
    committed = tmp_path / "results" / "search"
    _dummy_study(committed, "dqn", [12.0], space="narrow", planned=16)
    argv = ["dqn", "--out", str(tmp_path / "runs"), "--export", str(tmp_path / "results")]
    assert tune.main([*argv, "--trials", "17"]) == 2
    assert "only --resume dqn extends" in capsys.readouterr().err
    assert tune.main([*argv, "--trials", "17", "--resume", "dqn"]) == 2
    assert "space.name: study 'narrow', asked 'wide'" in capsys.readouterr().err
    assert tune.finished_trials(committed, "dqn") == 1
    assert not (tmp_path / "runs").exists()


def test_a_variant_studys_name_and_file_survive_hydras_override_grammar(tmp_path):
    """A variant's study name holds `=` (`podqn@front_end=linear`); unquoted, Hydra refused
    the sweep ("mismatched input '='") before any trial ran."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    name = tune.study_name("podqn", ["algo.front_end=linear"])
    out = tmp_path / "runs@x=y"  # a folder of the user's, `=` and all
    overrides = tune.sweep_overrides("podqn", "unknown", "wide", out, name, 24, 1, 0)
    parsed = {
        o.key_or_group: o.value() for o in OverridesParser.create().parse_overrides(overrides)
    }
    assert parsed["hydra.sweeper.study_name"] == "podqn@front_end=linear"
    assert parsed["hydra.sweeper.storage"] == tune.storage_url(out, name)
    assert parsed["out_dir"] == str(out)
    assert parsed["hydra.sweeper.n_trials"] == 24
