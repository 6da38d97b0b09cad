"""The root of every algorithm's config: what the train config's `algo` section is typed by.

Here, not in `algos/`, so that `conf/` depends on nothing above it: each algorithm's own
config (`algos.base.LearnerConfig`, `algos.podqn.PODQNConfig`, ...) extends this class in
the algorithm's module, and the entry points register those schemas by passing the
registry to `conf.schema.register_configs`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from conf.checks import Rule, check_fields


@dataclass
class AlgoConfig:
    """What every registry entry has: its name. Non-learning entries need nothing else."""

    name: str = "random"
    """Registry name (`algos.registry.ALGORITHMS`); selects the algorithm class."""

    RULES: ClassVar[dict[str, Rule]] = {"name": Rule("str")}
    UPDATE_NOT_COMPILED: ClassVar[str] = "has no update"
    """Why `compile_update=true` cannot compile this entry's update ("" where it can)."""

    def validate(self) -> None:
        """Raise naming the first field whose value its rule does not allow."""
        check_fields(self, "algo", self.RULES)
