"""The conditional part of every tuning study's search space (conf/tune.yaml).

Hydra's sweeper `params` cannot say "tau only when the target update is soft", so the
target-update rule and its one parameter are suggested here: a hard copy every
50-400 updates, or a soft update with tau in [0.005, 0.1] (log scale).
"""

from __future__ import annotations

from omegaconf import DictConfig
from optuna.trial import Trial

HARD_INTERVALS = (50, 100, 200, 400)
TAU_RANGE = (0.005, 0.1)


def target_update_space(config: DictConfig, trial: Trial) -> None:
    """Suggest algo.target_update, then algo.hard_update_interval or algo.tau."""
    rule = trial.suggest_categorical("algo.target_update", ["hard", "soft"])
    if rule == "hard":
        trial.suggest_categorical("algo.hard_update_interval", list(HARD_INTERVALS))
    else:
        trial.suggest_float("algo.tau", *TAU_RANGE, log=True)
