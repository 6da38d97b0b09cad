"""Every numeric field of every config dataclass, walked with bad values.

For each field the test tries a negative number, zero, NaN, infinity and a value of the
wrong type, and expects either an error that names the field or acceptance that is
listed below as a design decision (with the reason). A new numeric field that nobody
thought about fails here until it is validated or listed.
"""

from __future__ import annotations

import dataclasses
import math
import typing

import pytest

from algos.registry import ALGORITHMS
from conf.schema import BudgetConfig, LoggerConfig, TrainConfig
from envs.config import EnvConfig

CONFIG_CLASSES = {
    "env": EnvConfig,
    "budget": BudgetConfig,
    "logger": LoggerConfig,
    **{f"algo[{name}]": cls.config_class for name, cls in ALGORITHMS.items()},
}

ACCEPTED = {
    # budget: 0 means "none" or "at once", by design.
    ("budget", "eps_anneal_frames", 0): "epsilon starts at eps_min",
    ("budget", "learning_starts", 0): "update from the first batch",
    ("budget", "checkpoint_every", 0): "0 = checkpoint at every evaluation",
    ("budget", "absolute_episodes", 0): "0 = no absolute metric at the end of a run",
    # algo: the edges of [0, 1] are meaningful.
    ("algo", "gamma", 0): "a myopic learner",
    ("algo", "eps_min", 0): "greedy after annealing",
    ("algo", "updates_per_episode", 0): "collect without updating (a throughput check)",
    ("algo", "gae_lambda", 0): "one-step TD advantages (PPO)",
    ("algo", "entropy_coef", 0): "no entropy bonus (PPO)",
    # env: off switches and free reward weights.
    ("env", "rho0", 0): "no potential field range",
    ("env", "mu", 0): "no repulsion",
    ("env", "target_jitter", 0): "indeterminate targets stay as listed",
    ("env", "target_speed", 0): "static targets",
    # env, SPEC §8: the realism axes' off values.
    ("env", "detect_falloff", 0): "no falloff with distance",
    ("env", "false_alarm_prob", 0): "no phantom detections",
    ("env", "comm_delay", 0): "teammates' readings arrive at once",
    ("env", "wind_speed", 0): "no constant wind",
    ("env", "wind_gust", 0): "no gusts",
    # top level
    ("", "seed", 0): "the default seed",
    ("", "threads", 0): "0 keeps torch's default",
}
FREE_SIGN = {"a_t", "a_out", "a_move", "a_col", "r_t", "r_all", "r_move", "r_out", "r_col"}
FREE_SIGN |= {"a_obs", "r_obs"}  # SPEC §8.4's obstacle penalty, weighted like the others
"""Reward weights and magnitudes may be any finite number (e.g. a_t=0: targets pay nothing)."""


def numeric_fields(cls) -> list[tuple[str, type]]:
    hints = typing.get_type_hints(cls)
    return [
        (f.name, hints[f.name]) for f in dataclasses.fields(cls) if hints[f.name] in (int, float)
    ]


def bad_values(kind: type) -> list:
    values = [-1, 0, "seven"]
    if kind is float:
        values += [math.nan, math.inf]
    else:
        values += [0.5, True]
    return values


def cases():
    for label, cls in CONFIG_CLASSES.items():
        for name, kind in numeric_fields(cls):
            for value in bad_values(kind):
                yield pytest.param(label, cls, name, value, id=f"{label}.{name}={value!r}")
    for name, kind in numeric_fields(TrainConfig):
        for value in bad_values(kind):
            yield pytest.param("", TrainConfig, name, value, id=f"{name}={value!r}")


def make(cls, label: str, **values):
    if cls is TrainConfig:
        return TrainConfig(
            env=EnvConfig(), algo=ALGORITHMS["dqn"].config_class(name="dqn"),
            budget=BudgetConfig(), logger=LoggerConfig(), **values,
        )  # fmt: skip
    if label.startswith("algo["):
        return cls(name=label[5:-1], **values)
    return cls(**values)


@pytest.mark.parametrize(("label", "cls", "name", "value"), list(cases()))
def test_bad_values_are_rejected_naming_the_field_or_accepted_by_design(label, cls, name, value):
    section = label.split("[", 1)[0]
    config = make(cls, label, **{name: value})
    accepted = (section, name, value) in ACCEPTED and not isinstance(value, bool)
    accepted |= section == "env" and name in FREE_SIGN and isinstance(value, int | float)
    accepted &= not (isinstance(value, float) and not math.isfinite(value))
    accepted &= not isinstance(value, bool | str)
    if accepted:
        config.validate()
        return
    with pytest.raises(ValueError) as caught:
        config.validate()
    assert name in str(caught.value)


def test_every_default_config_is_valid():
    for label, cls in CONFIG_CLASSES.items():
        make(cls, label).validate()
    make(TrainConfig, "").validate()


def test_an_epsilon_that_would_grow_fails_naming_both_ends():
    config = ALGORITHMS["dqn"].config_class(name="dqn", eps_init=0.1, eps_min=0.5)
    with pytest.raises(ValueError, match=r"algo\.eps_min must be <= algo\.eps_init"):
        config.validate()


@pytest.mark.parametrize(
    ("section", "field", "value"),
    [
        ("budget", "total_frames", -5),
        ("budget", "eval_episodes", 0),
        ("algo", "eps_min", 2.0),
        ("algo", "target_update", "sometimes"),
        ("logger", "wandb_mode", "cloud"),
    ],
)
def test_the_issues_examples_fail_before_training(section, field, value, tmp_path):
    """`budget.total_frames=-5` used to "finish" with 0 frames; now it fails up front."""
    import algos.training.trainer as trainer
    from tests.conftest import compose_config

    cfg = compose_config("algo=dqn", "budget=smoke")
    setattr(getattr(cfg, section), field, value)
    with pytest.raises(ValueError, match=rf"{section}\.{field}"):
        trainer.train(cfg, tmp_path)
    assert not any(tmp_path.iterdir())
