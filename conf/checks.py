"""Value rules for config dataclasses: every bad field fails naming itself and what is allowed.

Hydra already enforces types for configs it composes; these rules catch the values a
type cannot (a negative frame count, NaN, an epsilon above 1) and the wrong types of
configs built directly in Python. Each config class lists its rules next to its fields
and calls `check_fields` from its `validate()`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


class ConfigValueError(ValueError):
    """A config field holds a value outside what its rule allows."""


@dataclass(frozen=True)
class Rule:
    """What one field may hold: a kind (int, float, str, bool, list of int), bounds, choices."""

    kind: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    """`low` itself is excluded (value > low rather than >= low)."""
    choices: tuple[Any, ...] | None = None

    def allows(self, value: Any) -> bool:
        if self.kind == "int_list":
            return isinstance(value, list | tuple) and all(
                Rule("int", self.low, self.high, self.low_open).allows(v) for v in value
            )
        if not _is_kind(value, self.kind):
            return False
        if self.choices is not None:
            return value in self.choices
        if self.kind in ("int", "float"):
            if not math.isfinite(value):
                return False
            if self.low is not None and (value <= self.low if self.low_open else value < self.low):
                return False
            if self.high is not None and value > self.high:
                return False
        return True

    def describe(self) -> str:
        if self.choices is not None:
            return f"one of {list(self.choices)}"
        noun = {
            "int": "an integer",
            "float": "a finite number",
            "str": "a string",
            "bool": "true or false",
            "int_list": "a list of integers",
        }[self.kind]
        bounds = []
        if self.low is not None:
            bounds.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            bounds.append(f"<= {self.high:g}")
        return noun + (" " + " and ".join(bounds) if bounds else "")


def _is_kind(value: Any, kind: str) -> bool:
    if kind == "bool":
        return isinstance(value, bool)
    if isinstance(value, bool):  # a bool is no number here: t_limit=True is not 1
        return False
    if kind == "int":
        return isinstance(value, int)
    if kind == "float":
        return isinstance(value, int | float)
    return isinstance(value, str)


def positive_int() -> Rule:
    return Rule("int", low=1)


def nonnegative_int() -> Rule:
    return Rule("int", low=0)


def positive_float() -> Rule:
    return Rule("float", low=0, low_open=True)


def nonnegative_float() -> Rule:
    return Rule("float", low=0)


def unit_interval(open_low: bool = False) -> Rule:
    """[0, 1], or (0, 1] with open_low."""
    return Rule("float", low=0, high=1, low_open=open_low)


def one_of(*choices: Any) -> Rule:
    kind = "bool" if all(isinstance(c, bool) for c in choices) else "str"
    return Rule(kind, choices=tuple(choices))


def check_fields(config: Any, prefix: str, rules: Mapping[str, Rule]) -> None:
    """Raise ConfigValueError for the first field of `config` that breaks its rule."""
    for name, rule in rules.items():
        value = getattr(config, name)
        if not rule.allows(value):
            label = f"{prefix}.{name}" if prefix else name
            raise ConfigValueError(f"{label} must be {rule.describe()}, got {value!r}")


def check_writable(field: str, folder: str) -> None:
    """ConfigValueError unless `folder` (a config's `field`) can be created and written:
    its nearest existing ancestor must be a writable folder. Checked before Hydra makes
    the run's folder, whose failure would be a traceback."""
    import os
    from pathlib import Path

    path = Path(folder).expanduser().absolute()
    ancestor = next(p for p in (path, *path.parents) if p.exists())
    if not ancestor.is_dir():
        raise ConfigValueError(
            f"{field}={folder!r} cannot hold run folders: {ancestor} is a file, not a folder"
        )
    if not os.access(ancestor, os.W_OK):
        raise ConfigValueError(
            f"{field}={folder!r} cannot hold run folders: {ancestor} is not writable "
            "(a read-only disk or folder); use another out_dir"
        )


def refuse(error: Exception) -> None:
    """End the program on a refused config: the one-line error on stderr and exit status
    2, no traceback under it. `HYDRA_FULL_ERROR=1` re-raises it for the full trace."""
    import os
    import sys

    if os.environ.get("HYDRA_FULL_ERROR") == "1":
        raise error
    print(f"error: {error}", file=sys.stderr)
    raise SystemExit(2)
