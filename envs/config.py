"""Typed, validated configuration of the UAV search environment (SPEC §2).

`EnvConfig` is the single source of truth for every environment parameter: the
batched TorchRL env, the PettingZoo view and the Hydra `env` group all read it.
Defaults are the paper's (Table 2) or, where the paper is silent, the spec's.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import ClassVar

import torch

SPAWN_MODES = ("corner", "edge", "random")
OBS_PRESETS = ("paper", "local", "team")
LAYOUTS = ("fixed", "shifted", "uniform")
# A shifted layout keeps every listed position at least this far inside each map edge.
SHIFT_MARGIN = 1.0
SHIFT_TOLERANCE = 1e-4
# The scenario label becomes a folder name: keep it to characters safe on every filesystem.
NAME_PATTERN = re.compile(r"[A-Za-z0-9_-]+")
CORNER_COLUMNS = 12
CORNER_SPACING = 4.0
CORNER_MARGIN = 2.0
DEFAULT_TARGETS_FILE = "paper_targets.csv"
# float32 has 24 significant bits: a coordinate of size L is rounded to about L * 2**-24.
# A map at most POSITION_RESOLUTION * speed wide keeps that below speed / 2**11 (a
# step is resolved to a part in two thousand). On a far larger map every displacement
# rounds away (width 1e9: each move becomes 0.0) and the run computes nonsense.
POSITION_RESOLUTION = 2.0**13
# Wind and gusts are bounded by this factor times the UAV's speed. Up to it a wind may
# exceed the UAV (a drift the policy must plan around, as SPEC §8.3 studies); past it the
# UAV's own flight is a minor term of every step and the run measures the wind, not the
# search. It also keeps float32 positions meaningful: wind_speed=1e9 rounded UAVs onto
# each other and counted 141 "collisions" per episode that never happened.
WIND_FACTOR = 2.0


class ConfigError(ValueError):
    """A bad environment configuration; the message names the field and what is allowed."""


@dataclass
class EnvConfig:
    """Every parameter of the search environment, named as in SPEC §2."""

    name: str = "custom"
    """Scenario label (letters, digits, _ and -); names output folders, never changes dynamics."""
    n_uavs: int = 3
    """Number of UAVs (the paper uses 3, 4 and 5)."""
    width: float = 50.0
    """Map width; the map spans [0, width] on x."""
    height: float = 50.0
    """Map height; the map spans [0, height] on y."""
    speed: float = 1.0
    """Constant flight speed v (distance per step)."""
    t_limit: int = 50
    """Steps per episode before truncation."""
    sensor_range: float = 7.5
    """A target closer than this to a UAV (after the move) is found."""
    rho0: float = 3.0
    """Range of the artificial potential field (paper's safe distance)."""
    mu: float = 0.8
    """Repulsion factor of the potential field (Eq. 23)."""
    d_min: float = 0.5
    """Distances below this count as d_min in the repulsion, so the push stays bounded."""
    apf: bool = True
    """Enable the artificial potential field."""
    collision_distance: float = 1.0
    """Two UAVs closer than this collide (penalty once per UAV per step)."""
    spawn: str = "corner"
    """Initial placement: corner | edge | random."""
    targets_file: str = ""
    """CSV with header id,determinate,x,y (a path, or the name of one shipped in envs/data);
    empty means the paper's Table 3 (shipped)."""
    layout: str = "fixed"
    """Target layout per episode: fixed (as listed) | shifted (one random offset) | uniform."""
    target_jitter: float = 2.0
    """Indeterminate targets move by U(-jitter, +jitter) per axis at every reset."""
    target_speed: float = 0.0
    """Step length of a per-step random walk of every target (0 = static targets)."""
    obs: str = "paper"
    """Observation preset: paper (own + teammates) | local (own) | team (paper + found flags)."""
    agent_id: bool = False
    """Append a one-hot UAV index to each observation."""
    a_t: float = 10.0
    """Weight of the target reward (Table 2)."""
    a_out: float = 3.0
    """Weight of the out-of-bounds penalty (Table 2)."""
    a_move: float = 1.0
    """Weight of the per-step movement cost (Table 2)."""
    a_col: float = 5.0
    """Weight of the collision penalty (Table 2)."""
    r_t: float = 10.0
    """Base reward for finding one target (split among the finders)."""
    r_all: float = 10.0
    """Base bonus when the last target is found (split evenly among all UAVs)."""
    r_move: float = 1.0
    """Base movement cost per UAV per step."""
    r_out: float = 10.0
    """Base penalty per UAV per step spent outside the map."""
    r_col: float = 10.0
    """Base penalty per colliding UAV per step."""
    # -- realism axes (SPEC §8); every default is "off" and leaves the env v2's bit for bit.
    detect_prob: float = 1.0
    """§8.1: p_d in (0, 1], probability that a UAV detects a target in sensor range."""
    detect_falloff: float = 0.0
    """§8.1: f in [0, 1]; the detection probability at distance d is p_d * (1 - f * d / r)."""
    false_alarm_prob: float = 0.0
    """§8.1: p_f in [0, 1), per UAV and step the chance of one phantom detection in c."""
    comm_range: float | None = None
    """§8.2: teammates farther apart than this receive nothing (None: unlimited)."""
    comm_delay: int = 0
    """§8.2: k >= 0 steps; a teammate's reading arrives k steps after it was made."""
    wind_speed: float = 0.0
    """§8.3: w >= 0, constant wind added to every UAV's displacement each step."""
    wind_direction: float | None = None
    """§8.3: wind heading in degrees; None draws one per episode (only when wind_speed > 0)."""
    wind_gust: float = 0.0
    """§8.3: s >= 0, per UAV, axis and step N(0, s^2) added to the displacement."""
    obstacles_file: str = ""
    """§8.4: CSV x,y,radius of no-fly discs; a bare name not found is looked up in envs/data."""
    a_obs: float = 5.0
    """§8.4: weight of the obstacle penalty."""
    r_obs: float = 10.0
    """§8.4: base penalty per UAV per step inside a disc."""

    FILE_FIELDS: ClassVar[tuple[str, ...]] = ("targets_file", "obstacles_file")
    """Fields that name a file the env reads: its contents are part of a run's identity."""

    def validate(self) -> None:
        """Raise ConfigError naming the first bad field and the allowed values."""
        if not isinstance(self.n_uavs, int) or isinstance(self.n_uavs, bool) or self.n_uavs < 1:
            raise ConfigError(f"n_uavs must be an integer >= 1, got {self.n_uavs!r}")
        if not isinstance(self.t_limit, int) or isinstance(self.t_limit, bool) or self.t_limit < 1:
            raise ConfigError(f"t_limit must be an integer >= 1, got {self.t_limit!r}")
        for name in ("width", "height", "speed", "sensor_range", "d_min", "collision_distance"):
            _require(name, getattr(self, name), strictly_positive=True)
        for name in ("rho0", "mu", "target_jitter", "target_speed"):
            _require(name, getattr(self, name), strictly_positive=False)
        names = ("a_t", "a_out", "a_move", "a_col", "a_obs", "r_t", "r_all", "r_move", "r_out")
        for name in (*names, "r_col", "r_obs"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"{name} must be a finite number, got {value!r}")
        largest = POSITION_RESOLUTION * self.speed
        if max(self.width, self.height) > largest:
            raise ConfigError(
                f"width and height must be at most {POSITION_RESOLUTION:g} x speed "
                f"(= {largest:g} for speed={self.speed:g}): on a larger map float32 positions "
                f"cannot resolve one step, got width={self.width!r}, height={self.height!r}; "
                "use a smaller map or a larger speed"
            )
        if self.spawn not in SPAWN_MODES:
            raise ConfigError(f"spawn must be one of {SPAWN_MODES}, got {self.spawn!r}")
        if self.obs not in OBS_PRESETS:
            raise ConfigError(f"obs must be one of {OBS_PRESETS}, got {self.obs!r}")
        if self.layout not in LAYOUTS:
            raise ConfigError(f"layout must be one of {LAYOUTS}, got {self.layout!r}")
        self._validate_realism()
        if not isinstance(self.name, str) or not NAME_PATTERN.fullmatch(self.name):
            raise ConfigError(
                "name must be a non-empty string of letters, digits, '_' and '-' (it becomes "
                f"a folder name), got {self.name!r}"
            )
        if self.spawn == "corner":
            rows = math.ceil(self.n_uavs / CORNER_COLUMNS)
            max_x = CORNER_MARGIN + CORNER_SPACING * (min(self.n_uavs, CORNER_COLUMNS) - 1)
            max_y = CORNER_MARGIN + CORNER_SPACING * (rows - 1)
            # Strictly inside the map: on 50 x 50 the 13th row would sit on the top edge.
            if max_x >= self.width or max_y >= self.height:
                capacity = _corner_capacity(self.width, self.height)
                raise ConfigError(
                    f"spawn='corner' fits at most {capacity} UAVs on a {self.width} x "
                    f"{self.height} map, got n_uavs={self.n_uavs}; use spawn='random' or "
                    "spawn='edge', or a larger map"
                )
        if self.spawn == "random":
            # Necessary condition: disks of radius rho0/2 around the UAVs are disjoint and lie
            # in the map grown by rho0/2, so their total area cannot exceed that rectangle's.
            # Catches hopeless cases at once instead of after every rejection-sampling try.
            radius = self.rho0 / 2
            grown = (self.width + 2 * radius) * (self.height + 2 * radius)
            if self.n_uavs * math.pi * radius**2 > grown:
                raise ConfigError(
                    f"spawn='random' cannot place n_uavs={self.n_uavs} UAVs at pairwise "
                    f"distance > rho0={self.rho0} on a {self.width} x {self.height} map (not "
                    "enough room); use fewer UAVs, a smaller rho0 or a larger map"
                )

    def _validate_realism(self) -> None:
        """The SPEC §8 fields: ranges, and comm_* never with obs='team'."""
        _require_in("detect_prob", self.detect_prob, 0.0, 1.0, "in (0, 1]", low_open=True)
        _require_in("detect_falloff", self.detect_falloff, 0.0, 1.0, "in [0, 1]")
        _require_in(
            "false_alarm_prob", self.false_alarm_prob, 0.0, 1.0, "in [0, 1)", high_open=True
        )
        strongest = WIND_FACTOR * self.speed
        for name in ("wind_speed", "wind_gust"):
            value = getattr(self, name)
            _require(name, value, strictly_positive=False)
            if value > strongest:
                raise ConfigError(
                    f"{name} must be in [0, {WIND_FACTOR:g} x speed] = [0, {strongest:g}] for "
                    f"speed={self.speed:g}, got {value!r}: a stronger drift outweighs the UAV's "
                    "own flight, so the run measures the wind rather than the search (and far "
                    "larger values round float32 positions onto each other)"
                )
        if self.comm_range is not None:
            _require("comm_range", self.comm_range, strictly_positive=False)
        delay = self.comm_delay
        if not isinstance(delay, int) or isinstance(delay, bool) or delay < 0:
            raise ConfigError(f"comm_delay must be an integer >= 0 (steps), got {delay!r}")
        # The last observation acted on is made at step t_limit - 1: a reading delayed by
        # t_limit or more never reaches a teammate, yet its ring buffer of comm_delay + 1
        # slots per env is allocated and copied at every step.
        if delay >= self.t_limit:
            raise ConfigError(
                f"comm_delay must be in [0, t_limit - 1] = [0, {self.t_limit - 1}] steps for "
                f"t_limit={self.t_limit}, got {delay!r}: a reading delayed by t_limit or more "
                "never arrives within an episode"
            )
        direction = self.wind_direction
        if direction is not None and (
            not isinstance(direction, int | float)
            or isinstance(direction, bool)
            or not math.isfinite(direction)
        ):
            raise ConfigError(
                f"wind_direction must be None (drawn per episode) or a finite number of "
                f"degrees, got {direction!r}"
            )
        if not isinstance(self.obstacles_file, str):
            raise ConfigError(
                f"obstacles_file must be a path (or '' for none), got {self.obstacles_file!r}"
            )
        if self.obs == "team" and (self.comm_range is not None or self.comm_delay > 0):
            raise ConfigError(
                "comm_range and comm_delay cannot be combined with obs='team' (the shared found "
                "flags would be a free channel); use obs='paper' or obs='local', or leave "
                "comm_range=None and comm_delay=0"
            )

    def file_path(self, field: str) -> Path | None:
        """The file a `FILE_FIELDS` field names: as given, else the file of that bare name
        shipped in envs/data (`large_targets.csv`, `obstacles_search.csv`); None if unset."""
        if field not in self.FILE_FIELDS:
            raise ValueError(f"{field!r} is not a file field; allowed: {self.FILE_FIELDS}")
        value = getattr(self, field)
        if not value:
            return None
        path = Path(value).expanduser()
        if path.is_file() or path.name != value:
            return path
        shipped = resources.files("envs.data").joinpath(value)
        return Path(str(shipped)) if shipped.is_file() else path

    def obstacles_path(self) -> Path | None:
        """The obstacles file to read (SPEC §8.4), or None."""
        return self.file_path("obstacles_file")

    def load_targets(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Positions [m, 2] (float32) and determinate flags [m] (bool) from the targets file."""
        path = self.file_path("targets_file")
        if path is not None:
            if not path.is_file():
                raise ConfigError(f"targets_file {self.targets_file!r} does not exist")
            text = path.read_text()
        else:
            path = Path(DEFAULT_TARGETS_FILE)
            text = resources.files("envs.data").joinpath(DEFAULT_TARGETS_FILE).read_text()
        positions, determinate = parse_targets(
            text, source=str(path), width=self.width, height=self.height
        )
        if self.layout == "shifted":
            check_shift_fits(positions, self.width, self.height, source=str(path))
        return positions, determinate

    @classmethod
    def from_kwargs(cls, **kwargs) -> EnvConfig:
        """Build from keyword arguments, rejecting unknown names with the list of known ones."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ConfigError(f"unknown env parameter(s) {unknown}; allowed: {sorted(known)}")
        config = cls(**kwargs)
        config.validate()
        return config


def _require(name: str, value, *, strictly_positive: bool) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = value > 0 if strictly_positive else value >= 0
    if not ok:
        bound = "> 0" if strictly_positive else ">= 0"
        raise ConfigError(f"{name} must be a finite number {bound}, got {value!r}")


def _require_in(
    name: str,
    value,
    low: float,
    high: float,
    allowed: str,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value > low if low_open else value >= low) and (
            value < high if high_open else value <= high
        )
    if not ok:
        raise ConfigError(f"{name} must be a number {allowed}, got {value!r}")


def _corner_capacity(width: float, height: float) -> int:
    # Grid lines MARGIN + SPACING * k strictly below the map size. The layout always wraps
    # after CORNER_COLUMNS, so a map narrower than that only ever fits its first row.
    columns = math.ceil((width - CORNER_MARGIN) / CORNER_SPACING)
    rows = math.ceil((height - CORNER_MARGIN) / CORNER_SPACING)
    if columns <= 0 or rows <= 0:
        return 0
    return columns if columns < CORNER_COLUMNS else CORNER_COLUMNS * rows


def check_shift_fits(positions: torch.Tensor, width: float, height: float, *, source: str) -> None:
    """Raise ConfigError if no translation puts every listed target in the shift window.

    The window is [SHIFT_MARGIN, width - SHIFT_MARGIN] x [SHIFT_MARGIN, height - SHIFT_MARGIN];
    a translation exists exactly when the layout's bounding box is no larger than it. The
    positions are float32, so a box that fits in decimal may exceed the room by rounding:
    SHIFT_TOLERANCE absorbs that (the offsets then stay within it of the window).
    """
    span_x, span_y = (positions.amax(dim=0) - positions.amin(dim=0)).tolist()
    room_x, room_y = width - 2 * SHIFT_MARGIN, height - 2 * SHIFT_MARGIN
    if span_x > room_x + SHIFT_TOLERANCE or span_y > room_y + SHIFT_TOLERANCE:
        raise ConfigError(
            f"layout='shifted' needs the targets of {source!r} (bounding box {span_x:g} x "
            f"{span_y:g}) to fit inside [{SHIFT_MARGIN:g}, {width - SHIFT_MARGIN:g}] x "
            f"[{SHIFT_MARGIN:g}, {height - SHIFT_MARGIN:g}] (at most {max(room_x, 0):g} x "
            f"{max(room_y, 0):g}); use layout='fixed' or layout='uniform', a smaller layout "
            "or a larger map"
        )


_TRUE = {"true", "1", "yes"}
_FALSE = {"false", "0", "no"}


def parse_targets(
    text: str, *, source: str, width: float, height: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Parse a targets CSV (header id,determinate,x,y); errors name the file and the row."""
    rows = list(csv.reader(line for line in text.splitlines() if line.strip()))
    expected = ["id", "determinate", "x", "y"]
    if not rows or [cell.strip().lower() for cell in rows[0]] != expected:
        raise ConfigError(f"targets_file {source!r}: the header must be {','.join(expected)}")
    positions, determinate = [], []
    for line_no, row in enumerate(rows[1:], start=2):
        if len(row) != 4:
            raise ConfigError(f"targets_file {source!r} line {line_no}: expected 4 columns")
        flag = row[1].strip().lower()
        if flag not in _TRUE | _FALSE:
            raise ConfigError(
                f"targets_file {source!r} line {line_no}: determinate must be true or false, "
                f"got {row[1]!r}"
            )
        try:
            x, y = float(row[2]), float(row[3])
        except ValueError:
            raise ConfigError(
                f"targets_file {source!r} line {line_no}: x and y must be numbers"
            ) from None
        if not (0.0 <= x <= width and 0.0 <= y <= height):
            raise ConfigError(
                f"targets_file {source!r} line {line_no}: target ({x}, {y}) is outside the "
                f"map [0, {width}] x [0, {height}]"
            )
        positions.append((x, y))
        determinate.append(flag in _TRUE)
    if not positions:
        raise ConfigError(f"targets_file {source!r}: needs at least one target row")
    return torch.tensor(positions, dtype=torch.float32), torch.tensor(determinate)
