"""The realism axes of SPEC §8 as batched tensor functions: sensor, comms, wind, obstacles.

Every function works on a leading batch dimension `B` and loops over neither envs nor
UAVs. `envs.uav_search` calls them through small hooks, and only when the axis is on:
with every field at its default nothing here runs and nothing is drawn, so the env is
v2's bit for bit (tests/test_env_defaults_v2.py).

Draw order, all from the env's generator and only for the axes that are on:
- reset (after spawn and targets): the wind heading `[B]` (wind_speed > 0 and
  wind_direction None), then the first reading's detections `[B, n, m]` (noisy sensor)
  and phantoms `[B, n]` (false_alarm_prob > 0);
- step: the gusts `[B, n, 2]` (wind_gust > 0), then the target walk (if any, v2's own
  draw), then detections `[B, n, m]`, then phantoms `[B, n]`.

World keys added (only when the axis is on): "count" `[B, n]` (the sensor's count c),
"sent" `[B, k+1, n, 5]` and "linked" `[B, k+1, n, n]` (the comms ring buffer: each
step's readings and who was within comm_range of whom, written at slot t % (k+1)),
"wind" `[B, 2]` (the episode's wind velocity).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import torch

from envs.config import ConfigError, EnvConfig

READING_SIZE = 5
MAX_DISCS = 10_000
"""Rows an obstacles file may hold. Every step measures every UAV against every disc
(`[B, n, K]` temporaries, `conf.resources`), so the cost of a step grows with the disc
count: a 2M-disc file was accepted and ran for minutes. A map needs far fewer discs."""
BLOCK_SIZE = READING_SIZE + 1  # a delivered teammate reading and its received flag


# -- which axes are on ----------------------------------------------------------------
def noisy_detection(config: EnvConfig) -> bool:
    """§8.1: detections are drawn (p_d < 1 or f > 0)."""
    return config.detect_prob < 1.0 or config.detect_falloff > 0.0


def false_alarms(config: EnvConfig) -> bool:
    return config.false_alarm_prob > 0.0


def sensor_counts(config: EnvConfig) -> bool:
    """The reading's count is the sensor's (drawn), kept in the world as "count"."""
    return noisy_detection(config) or false_alarms(config)


def limited_comms(config: EnvConfig) -> bool:
    """§8.2: teammate blocks carry a received flag and may be late or missing."""
    return config.comm_range is not None or config.comm_delay > 0


def teammate_blocks(config: EnvConfig) -> bool:
    return limited_comms(config) and config.obs != "local"


def windy(config: EnvConfig) -> bool:
    return config.wind_speed > 0.0 or config.wind_gust > 0.0


# -- §8.1 sensor ----------------------------------------------------------------------
def detection_probability(distances: torch.Tensor, config: EnvConfig) -> torch.Tensor:
    """p_d * (1 - f * d / r) for UAV-target distances d (meaningful inside d < r)."""
    falloff = 1.0 - config.detect_falloff * distances / config.sensor_range
    return config.detect_prob * falloff


def detect(
    distances: torch.Tensor,
    in_range: torch.Tensor,
    config: EnvConfig,
    generator: torch.Generator | None,
) -> torch.Tensor:
    """Detections `[B, n, m]`: in range and a uniform draw below the detection probability.

    Draws `[B, n, m]` only when detection is noisy; otherwise every target in range is seen.
    """
    if not noisy_detection(config):
        return in_range
    draw = torch.rand(distances.shape, generator=generator, device=distances.device)
    return in_range & (draw < detection_probability(distances, config))


def count_with_phantoms(
    detected: torch.Tensor, config: EnvConfig, generator: torch.Generator | None
) -> torch.Tensor:
    """The reading's count c `[B, n]` (int64): detections plus at most one phantom."""
    count = detected.sum(dim=-1)
    if false_alarms(config):
        draw = torch.rand(count.shape, generator=generator, device=count.device)
        count = count + (draw < config.false_alarm_prob).to(count.dtype)
    return count


def first_count(
    positions: torch.Tensor,
    targets: torch.Tensor,
    config: EnvConfig,
    generator: torch.Generator | None,
) -> torch.Tensor:
    """The count of the reading at reset, drawn like a step's (detections, then phantoms)."""
    distances = torch.linalg.vector_norm(positions.unsqueeze(-2) - targets.unsqueeze(-3), dim=-1)
    detected = detect(distances, distances < config.sensor_range, config, generator)
    return count_with_phantoms(detected, config, generator)


def max_count_fraction(config: EnvConfig, n_targets: int) -> float:
    """Upper bound of c/m in a reading: (m + 1)/m with false alarms, else 1."""
    return (n_targets + 1) / n_targets if false_alarms(config) else 1.0


# -- §8.2 communication ---------------------------------------------------------------
def empty_mailbox(config: EnvConfig, batch: int, device: torch.device) -> dict[str, torch.Tensor]:
    """The ring buffer of a fresh episode: k + 1 slots of readings and links, all empty."""
    slots, n = config.comm_delay + 1, config.n_uavs
    return {
        "sent": torch.zeros(batch, slots, n, READING_SIZE, device=device),
        "linked": torch.zeros(batch, slots, n, n, dtype=torch.bool, device=device),
    }


def in_touch(positions: torch.Tensor, config: EnvConfig) -> torch.Tensor:
    """`[B, n, n]`: UAVs i and j are within comm_range of each other (always, if None)."""
    batch, n = positions.shape[:2]
    if config.comm_range is None:
        return torch.ones(batch, n, n, dtype=torch.bool, device=positions.device)
    offsets = positions.unsqueeze(-2) - positions.unsqueeze(-3)
    return torch.linalg.vector_norm(offsets, dim=-1) <= config.comm_range


def post_readings(
    world: dict[str, torch.Tensor], own: torch.Tensor, config: EnvConfig
) -> dict[str, torch.Tensor]:
    """The ring buffer with this step's readings `[B, n, 5]` written at slot t % (k + 1).

    Writing the same step twice (a partial reset re-observes the other rows) is a no-op.
    """
    batch = own.shape[0]
    rows = torch.arange(batch, device=own.device)
    slot = world["t"] % (config.comm_delay + 1)
    sent, linked = world["sent"].clone(), world["linked"].clone()
    sent[rows, slot] = own
    linked[rows, slot] = in_touch(world["positions"], config)
    return {"sent": sent, "linked": linked}


def delivered_blocks(
    world: dict[str, torch.Tensor], config: EnvConfig, order: torch.Tensor
) -> torch.Tensor:
    """Teammate blocks `[B, n, 6(n-1)]`: [reading made k steps ago, received] in the order
    of `order[:, 1:]`, or six zeros where nothing arrived (t < k, or out of range then)."""
    batch, slots, n, _ = world["sent"].shape
    rows = torch.arange(batch, device=order.device)
    delay = config.comm_delay
    slot = (world["t"] - delay) % slots
    sent = world["sent"][rows, slot]  # [B, n, 5], readings made at t - k
    arrived = (world["t"] >= delay).view(batch, 1, 1)
    linked = world["linked"][rows, slot] & arrived  # [B, n, n]
    mates = order[:, 1:]  # [n, n-1]
    received = linked[:, torch.arange(n, device=order.device).unsqueeze(-1), mates]
    readings = sent[:, mates]  # [B, n, n-1, 5]
    readings = torch.where(received.unsqueeze(-1), readings, torch.zeros_like(readings))
    blocks = torch.cat((readings, received.unsqueeze(-1).to(readings.dtype)), dim=-1)
    return blocks.reshape(batch, n, BLOCK_SIZE * (n - 1))


def out_of_touch(observation: torch.Tensor, config: EnvConfig) -> torch.Tensor:
    """`[*, n]` bool: the UAV received no teammate's reading (all received flags 0);
    all False without teammate blocks (everyone always hears everyone)."""
    if not teammate_blocks(config):
        return torch.zeros(observation.shape[:-1], dtype=torch.bool, device=observation.device)
    mates = config.n_uavs - 1
    blocks = observation[..., READING_SIZE : READING_SIZE + BLOCK_SIZE * mates]
    return ~(blocks.unflatten(-1, (mates, BLOCK_SIZE))[..., -1] > 0.5).any(dim=-1)


def observation_dim(config: EnvConfig) -> int:
    """obs_dim with teammate blocks: 5 + 6(n - 1), plus n with agent_id."""
    base = READING_SIZE + BLOCK_SIZE * (config.n_uavs - 1)
    return base + (config.n_uavs if config.agent_id else 0)


def observation_bounds(config: EnvConfig, n_targets: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature (low, high) of an observation with teammate blocks (PettingZoo spaces)."""
    top = max_count_fraction(config, n_targets)
    reading_low = np.array([-np.inf, -np.inf, -1.0, -1.0, 0.0], dtype=np.float32)
    reading_high = np.array([np.inf, np.inf, 1.0, 1.0, top], dtype=np.float32)
    # A missing block is six zeros, so the positions' bounds stay unbounded around 0.
    block_low = np.append(reading_low, np.float32(0.0))
    block_high = np.append(reading_high, np.float32(1.0))
    mates, ids = config.n_uavs - 1, config.n_uavs if config.agent_id else 0
    low = np.concatenate((reading_low, np.tile(block_low, mates), np.zeros(ids, np.float32)))
    high = np.concatenate((reading_high, np.tile(block_high, mates), np.ones(ids, np.float32)))
    assert low.shape[0] == observation_dim(config)
    return low.astype(np.float32), high.astype(np.float32)


def communicated_observation(
    own: torch.Tensor, world: dict[str, torch.Tensor], config: EnvConfig, order: torch.Tensor
) -> torch.Tensor:
    """`[B, n, obs_dim]`: the own fresh reading, the delivered blocks, the optional id."""
    obs = torch.cat((own, delivered_blocks(world, config, order)), dim=-1)
    if config.agent_id:
        batch, n = own.shape[:2]
        eye = torch.eye(n, device=obs.device, dtype=obs.dtype).expand(batch, n, n)
        obs = torch.cat((obs, eye), dim=-1)
    return obs


# -- §8.3 wind ------------------------------------------------------------------------
def episode_wind(
    config: EnvConfig, batch: int, generator: torch.Generator | None, device: torch.device
) -> torch.Tensor:
    """The wind velocity `[B, 2]` of fresh episodes; draws a heading `[B]` only when
    wind_speed > 0 and wind_direction is None."""
    if config.wind_speed == 0.0:
        return torch.zeros(batch, 2, device=device)
    if config.wind_direction is None:
        heading = torch.rand(batch, generator=generator, device=device) * (2 * math.pi)
    else:
        heading = torch.full((batch,), math.radians(config.wind_direction), device=device)
    return config.wind_speed * torch.stack((torch.cos(heading), torch.sin(heading)), dim=-1)


def wind_displacement(
    wind: torch.Tensor, n_uavs: int, config: EnvConfig, generator: torch.Generator | None
) -> torch.Tensor:
    """This step's drift `[B, n, 2]`: the episode's wind plus N(0, s^2) per UAV and axis."""
    drift = wind.unsqueeze(-2).expand(wind.shape[0], n_uavs, 2)
    if config.wind_gust > 0.0:
        gust = torch.randn(drift.shape, generator=generator, device=wind.device)
        drift = drift + config.wind_gust * gust
    return drift


# -- §8.4 obstacles -------------------------------------------------------------------
def parse_obstacles(text: str, *, source: str, width: float, height: float) -> torch.Tensor:
    """Discs `[K, 3]` (x, y, radius) from a CSV with header x,y,radius; errors name the row."""
    lines = [line for line in text.splitlines() if line.strip()]
    if len(lines) - 1 > MAX_DISCS:
        raise ConfigError(
            f"obstacles_file {source!r}: {len(lines) - 1} disc rows, at most {MAX_DISCS} allowed "
            "(every step measures every UAV against every disc, so its cost grows with the "
            "disc count); merge or drop discs"
        )
    rows = list(csv.reader(lines))
    expected = ["x", "y", "radius"]
    if not rows or [cell.strip().lower() for cell in rows[0]] != expected:
        raise ConfigError(f"obstacles_file {source!r}: the header must be {','.join(expected)}")
    discs = []
    for line_no, row in enumerate(rows[1:], start=2):
        where = f"obstacles_file {source!r} line {line_no}"
        if len(row) != 3:
            raise ConfigError(f"{where}: expected 3 columns (x,y,radius)")
        try:
            x, y, radius = (float(cell) for cell in row)
        except ValueError:
            raise ConfigError(f"{where}: x, y and radius must be numbers") from None
        if not all(math.isfinite(v) for v in (x, y, radius)):
            raise ConfigError(f"{where}: x, y and radius must be finite")
        if radius < 0:
            raise ConfigError(f"{where}: radius must be >= 0, got {radius}")
        if not (0.0 <= x <= width and 0.0 <= y <= height):
            raise ConfigError(
                f"{where}: disc centre ({x}, {y}) is outside the map [0, {width}] x [0, {height}]"
            )
        discs.append((x, y, radius))
    if not discs:
        raise ConfigError(f"obstacles_file {source!r}: needs at least one disc row")
    return torch.tensor(discs, dtype=torch.float32)


def load_obstacles(config: EnvConfig) -> torch.Tensor | None:
    """The discs `[K, 3]` of `config.obstacles_file` (None without one), checked row by row
    (`parse_obstacles`); an unreadable file is a ConfigError naming obstacles_file."""
    path = config.obstacles_path()
    if path is None:
        return None
    try:
        text = Path(path).read_text()
    except OSError as error:
        raise ConfigError(
            f"obstacles_file {str(path)!r} cannot be read ({error.strerror or error})"
        ) from None
    return parse_obstacles(text, source=str(path), width=config.width, height=config.height)


def inside_discs(positions: torch.Tensor, discs: torch.Tensor) -> torch.Tensor:
    """`[B, n]`: the UAV is strictly inside some disc."""
    distances = torch.linalg.vector_norm(positions.unsqueeze(-2) - discs[:, :2], dim=-1)
    return (distances < discs[:, 2]).any(dim=-1)


def check_room_outside(discs: torch.Tensor, config: EnvConfig) -> None:
    """Raise ConfigError if one disc covers the whole map: no UAV could ever start outside
    the discs, and the spawn's redraws would fail blaming rho0 and the UAV count."""
    corners = torch.tensor(
        [[0.0, 0.0], [config.width, 0.0], [0.0, config.height], [config.width, config.height]]
    )
    farthest = torch.cdist(discs[:, :2], corners).amax(dim=-1)  # [K]: the farthest corner
    covering = (farthest < discs[:, 2]).nonzero()
    if len(covering):
        index = int(covering[0, 0])
        x, y, radius = discs[index].tolist()
        raise ConfigError(
            f"obstacles_file {config.obstacles_file!r}: disc {index + 1} (x={x:g}, y={y:g}, "
            f"radius={radius:g}) covers the whole {config.width:g} x {config.height:g} map, so "
            "no UAV can start outside it; use a smaller radius"
        )


def check_spawn_clear(positions: torch.Tensor, discs: torch.Tensor, config: EnvConfig) -> None:
    """Raise ConfigError if a fixed (corner or edge) spawn point lies inside a disc."""
    inside = inside_discs(positions[:1], discs)[0]
    if bool(inside.any()):
        uav = int(inside.nonzero()[0, 0])
        x, y = positions[0, uav].tolist()
        raise ConfigError(
            f"obstacles_file {config.obstacles_file!r}: spawn={config.spawn!r} puts UAV {uav} "
            f"at ({x:g}, {y:g}) inside a disc; use spawn='random' (redrawn out of every disc) "
            "or move the disc"
        )


def disc_repulsion(positions: torch.Tensor, discs: torch.Tensor, config: EnvConfig):
    """The potential field's push `[B, n, 2]` away from every disc centre (SPEC §8.4).

    As from a UAV (Eq. 23) with d the distance to the disc's edge (0 inside): active when
    d <= rho0, magnitude mu * v / max(d, d_min). A UAV exactly at a centre is pushed +x.
    """
    offsets = positions.unsqueeze(-2) - discs[:, :2]  # [B, n, K, 2]
    centre_distance = torch.linalg.vector_norm(offsets, dim=-1)
    edge_distance = (centre_distance - discs[:, 2]).clamp_min(0.0)
    at_centre = (centre_distance == 0).unsqueeze(-1)
    plus_x = torch.tensor([1.0, 0.0], device=positions.device, dtype=positions.dtype)
    directions = torch.where(
        at_centre, plus_x, offsets / centre_distance.clamp_min(1e-12).unsqueeze(-1)
    )
    magnitude = config.mu * config.speed / edge_distance.clamp_min(config.d_min)
    weights = torch.where(edge_distance <= config.rho0, magnitude, torch.zeros_like(magnitude))
    return (weights.unsqueeze(-1) * directions).sum(dim=-2)


def obstacle_penalty(inside: torch.Tensor, config: EnvConfig) -> torch.Tensor:
    """`[B, n]`: a_obs * r_obs for every UAV inside a disc this step."""
    return config.a_obs * config.r_obs * inside.to(torch.float32)
