"""The search world's rules as batched tensor functions (SPEC §2).

Everything here works on a leading batch dimension `B` and loops over neither envs nor
UAVs. The TorchRL env (`envs.uav_search`) and the PettingZoo view both call these
functions, so the two can never drift apart.

Shapes: positions `[B, n, 2]`, yaw `[B, n]`, targets `[B, m, 2]`, found `[B, m]`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import torch

from envs.config import (
    CORNER_COLUMNS,
    CORNER_MARGIN,
    CORNER_SPACING,
    SHIFT_MARGIN,
    ConfigError,
    EnvConfig,
)
from envs.realism import inside_discs

YAW_STEP = math.pi / 18  # 10 degrees per turn action [§3.1, Eq. 1]
# Action index -> yaw change: 0 keeps the yaw, 1 turns counter-clockwise, 2 clockwise.
YAW_DELTAS = (0.0, YAW_STEP, -YAW_STEP)
RANDOM_SPAWN_TRIES = 1000


def wrap_angle(angle: torch.Tensor) -> torch.Tensor:
    """Wrap to (-pi, pi]; pi stays pi and -pi becomes pi."""
    return angle - 2 * math.pi * torch.ceil((angle - math.pi) / (2 * math.pi))


def pairwise_offsets(positions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """offsets[b, i, j] = p_i - p_j `[B, n, n, 2]` and their norms `[B, n, n]`."""
    offsets = positions.unsqueeze(-2) - positions.unsqueeze(-3)
    return offsets, torch.linalg.vector_norm(offsets, dim=-1)


def repulsion(
    positions: torch.Tensor, config: EnvConfig, constants: StepConstants | None = None
) -> torch.Tensor:
    """Artificial potential field push `[B, n, 2]` from the positions at step start (Eq. 23).

    UAV i is pushed away from every other UAV j with d_ij <= rho0 along (p_i - p_j)/d_ij,
    with magnitude mu * v / max(d_ij, d_min). Two UAVs at exactly the same point get the
    direction they would have if UAV k sat at angle 2*pi*k/n on a vanishingly small
    circle, so coincident UAVs separate deterministically and the result is never NaN.
    """
    constants = constants or step_constants(positions.shape[-2], positions.device, positions.dtype)
    offsets, distances = pairwise_offsets(positions)
    coincident = (distances == 0).unsqueeze(-1)
    directions = torch.where(
        coincident,
        constants.coincident.expand_as(offsets),
        offsets / distances.clamp_min(1e-12).unsqueeze(-1),
    )
    active = (distances <= config.rho0) & constants.not_self
    magnitude = config.mu * config.speed / distances.clamp_min(config.d_min)
    weights = torch.where(active, magnitude, torch.zeros_like(magnitude)).unsqueeze(-1)
    return (weights * directions).sum(dim=-2)


class StepConstants(NamedTuple):
    """The per-step constant tensors of `move` / `score_step` for n UAVs on one device.

    Built once at env construction (`UAVSearchEnv` keeps one and rebuilds it on `to`) and
    passed in, so a step creates no tensors from Python values and reads no cache:
    `torch.compile` traces it without a guard on a cache's state. Functions called
    without one build it on the spot (same values, so the same results).
    """

    yaw_deltas: torch.Tensor  # [3] action index -> yaw change
    not_self: torch.Tensor  # [n, n] bool, False on the diagonal
    coincident: torch.Tensor  # [n, n, 2] push directions of coincident UAVs


def step_constants(
    n: int, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32
) -> StepConstants:
    """`StepConstants` for n UAVs: UAV k of a coincident group sits at angle 2*pi*k/n."""
    angles = 2 * math.pi * torch.arange(n, device=device).to(dtype) / n
    circle = torch.stack((torch.cos(angles), torch.sin(angles)), dim=-1)
    fallback = circle.unsqueeze(-2) - circle.unsqueeze(-3)  # nonzero off-diagonal
    coincident = fallback / torch.linalg.vector_norm(fallback, dim=-1, keepdim=True).clamp_min(
        1e-12
    )
    return StepConstants(
        yaw_deltas=torch.tensor(YAW_DELTAS, dtype=dtype, device=device),
        not_self=~torch.eye(n, dtype=torch.bool, device=device),
        coincident=coincident,
    )


def move(
    positions: torch.Tensor,
    yaw: torch.Tensor,
    action: torch.Tensor,
    config: EnvConfig,
    constants: StepConstants | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One synchronous step: turn, then fly v along the new yaw plus the repulsion."""
    constants = constants or step_constants(positions.shape[-2], positions.device, positions.dtype)
    new_yaw = wrap_angle(yaw + constants.yaw_deltas[action.long()])
    velocity = config.speed * torch.stack((torch.cos(new_yaw), torch.sin(new_yaw)), dim=-1)
    if config.apf and positions.shape[-2] > 1:
        velocity = velocity + repulsion(positions, config, constants)
    return positions + velocity, new_yaw


class StepOutcome(NamedTuple):
    """What one step produced, besides the new positions."""

    found: torch.Tensor  # [B, m] bool, after this step
    agent_reward: torch.Tensor  # [B, n]
    outside: torch.Tensor  # [B, n] bool
    colliding: torch.Tensor  # [B, n] bool
    newly_found: torch.Tensor  # [B, m] bool
    in_range: torch.Tensor  # [B, n, m] bool: target within sensor range of UAV


def score_step(
    positions: torch.Tensor,
    targets: torch.Tensor,
    found: torch.Tensor,
    config: EnvConfig,
    constants: StepConstants | None = None,
    detect: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
) -> StepOutcome:
    """Detection, per-UAV credit and the four-part reward after a move (SPEC §2.4).

    `detect(distances, in_range)` (SPEC §8.1 hook, `envs.realism.detect`) returns which
    targets in range each UAV detects; None: every target in range is detected.
    """
    n = positions.shape[-2]
    distances_to_targets = _distances_to_targets(positions, targets)
    in_range = distances_to_targets < config.sensor_range
    if detect is not None:  # SPEC §8.1: only detected targets are found and counted
        in_range = detect(distances_to_targets, in_range)
    newly_found = in_range.any(dim=-2) & ~found
    found_after = found | newly_found
    finders = in_range & newly_found.unsqueeze(-2)  # [B, n, m]
    finder_count = finders.sum(dim=-2, keepdim=True).clamp_min(1)
    credit = (finders / finder_count).sum(dim=-1)  # each new target pays 1 in total
    all_found_now = (newly_found.any(dim=-1) & found_after.all(dim=-1)).to(positions.dtype)
    x, y = positions[..., 0], positions[..., 1]
    outside = (x < 0) | (x > config.width) | (y < 0) | (y > config.height)
    if n > 1:
        not_self = (constants or step_constants(n, positions.device, positions.dtype)).not_self
        _, distances = pairwise_offsets(positions)
        colliding = ((distances < config.collision_distance) & not_self).any(dim=-1)
    else:
        colliding = torch.zeros_like(outside)
    reward = (
        config.a_t * (config.r_t * credit + config.r_all * all_found_now.unsqueeze(-1) / n)
        - config.a_move * config.r_move
        - config.a_out * config.r_out * outside.to(positions.dtype)
        - config.a_col * config.r_col * colliding.to(positions.dtype)
    )
    return StepOutcome(found_after, reward, outside, colliding, newly_found, in_range)


def _distances_to_targets(positions: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    # Explicit differences rather than cdist: cdist's matmul path is not exact, which
    # would make detection at sensor_range - eps depend on the batch size.
    return torch.linalg.vector_norm(positions.unsqueeze(-2) - targets.unsqueeze(-3), dim=-1)


def targets_in_range(positions: torch.Tensor, targets: torch.Tensor, config: EnvConfig):
    """Count of targets (found or not) within sensor range of each UAV `[B, n]`."""
    in_range = _distances_to_targets(positions, targets) < config.sensor_range
    return in_range.sum(dim=-1)


def spawn(
    config: EnvConfig,
    batch: int,
    generator: torch.Generator | None,
    device: torch.device,
    discs: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Initial positions `[batch, n, 2]` and yaw `[batch, n]` for the configured spawn mode.

    `discs` `[K, 3]` (SPEC §8.4 hook): random spawns are also redrawn out of every disc.
    """
    n = config.n_uavs
    index = torch.arange(n, device=device, dtype=torch.float32)
    if config.spawn == "corner":
        xy = torch.stack(
            (
                CORNER_MARGIN + CORNER_SPACING * (index % CORNER_COLUMNS),
                CORNER_MARGIN
                + CORNER_SPACING * torch.div(index, CORNER_COLUMNS, rounding_mode="floor"),
            ),
            dim=-1,
        )
        yaw = torch.full((n,), math.pi / 4, device=device)
        return xy.expand(batch, n, 2).clone(), yaw.expand(batch, n).clone()
    if config.spawn == "edge":
        xs = config.width * (index + 1) / (n + 1)
        xy = torch.stack((xs, torch.full_like(xs, CORNER_MARGIN)), dim=-1)
        yaw = torch.full((n,), math.pi / 2, device=device)
        return xy.expand(batch, n, 2).clone(), yaw.expand(batch, n).clone()
    return _random_spawn(config, batch, generator, device, discs)


def _random_spawn(config, batch, generator, device, discs=None):
    """Uniform positions with all pairwise distances > rho0, by vectorised rejection.

    Each try redraws only the UAVs that are too close to a lower-indexed UAV, so a
    crowded map converges far faster than redrawing whole rows.
    """
    n = config.n_uavs
    scale = torch.tensor([config.width, config.height], device=device)
    positions = torch.rand((batch, n, 2), generator=generator, device=device) * scale
    lower = torch.ones(n, n, dtype=torch.bool, device=device).tril(-1)  # j < i
    for _ in range(RANDOM_SPAWN_TRIES):
        _, distances = pairwise_offsets(positions)
        bad = ((distances <= config.rho0) & lower).any(dim=-1)  # [B, n]
        if discs is not None:  # SPEC §8.4: no UAV starts inside a no-fly disc
            bad = bad | inside_discs(positions, discs)
        if not bad.any():
            break
        redraw = torch.rand((batch, n, 2), generator=generator, device=device) * scale
        positions = torch.where(bad.unsqueeze(-1), redraw, positions)
    else:  # blame what blocks: the discs if a UAV is still inside one, else the crowding
        why, fix = f"at pairwise distance > rho0={config.rho0}", "fewer UAVs, a smaller rho0"
        if discs is not None and bool(inside_discs(positions, discs).any()):
            why, fix = (
                f"outside the discs of obstacles_file {config.obstacles_file!r}",
                "fewer discs",
            )
        raise ConfigError(
            f"spawn='random' could not place n_uavs={n} UAVs {why} on a {config.width} x "
            f"{config.height} map in {RANDOM_SPAWN_TRIES} tries; use {fix} or a larger map"
        )
    yaw = wrap_angle((torch.rand((batch, n), generator=generator, device=device) * 2 - 1) * math.pi)
    return positions, yaw


def place_targets(
    listed: torch.Tensor,
    determinate: torch.Tensor,
    config: EnvConfig,
    batch: int,
    generator: torch.Generator | None,
) -> torch.Tensor:
    """Targets `[batch, m, 2]` for one episode per row, by `config.layout` (SPEC §2.2).

    - fixed: determinate targets as listed, indeterminate ones jittered, clipped to the map;
    - shifted: the whole listed layout translated by one offset per row, uniform over
      `shift_bounds`, then jittered and clipped as in fixed;
    - uniform: every target uniform on the map (the listed positions only give m).

    Draw order, from `generator`: shifted draws the offsets `[batch, 1, 2]` first, then
    fixed and shifted draw the jitter `[batch, m, 2]`; uniform draws `[batch, m, 2]` only.
    So fixed consumes the stream exactly as it did before layouts existed.
    """
    device, shape = listed.device, (batch, *listed.shape)
    if config.layout == "uniform":
        return torch.rand(shape, generator=generator, device=device) * _map_size(config, listed)
    if config.layout == "shifted":
        low, high = shift_bounds(listed, config)
        u = torch.rand((batch, 1, 2), generator=generator, device=device)
        listed = listed + (low + u * (high - low))
    noise = torch.rand(shape, generator=generator, device=device)
    noise = (noise * 2 - 1) * config.target_jitter
    noise = noise * (~determinate).unsqueeze(-1).to(noise.dtype)
    return clip_to_map(listed + noise, config)


def shift_bounds(listed: torch.Tensor, config: EnvConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Lowest and highest offsets `[2]` that keep every listed target in the shift window.

    The window is `[SHIFT_MARGIN, width - SHIFT_MARGIN] x [SHIFT_MARGIN, height - SHIFT_MARGIN]`;
    `EnvConfig.load_targets` has already checked that low <= high on both axes.
    """
    low = SHIFT_MARGIN - listed.amin(dim=0)
    high = (_map_size(config, listed) - SHIFT_MARGIN) - listed.amax(dim=0)
    return low, high


def _map_size(config: EnvConfig, like: torch.Tensor) -> torch.Tensor:
    """(width, height) `[2]` on `like`'s device and dtype (a constant to `torch.compile`)."""
    return torch.tensor((config.width, config.height), device=like.device, dtype=like.dtype)


def random_walk(
    targets: torch.Tensor, config: EnvConfig, generator: torch.Generator | None
) -> torch.Tensor:
    """Every target steps `target_speed` in a uniform random direction, clipped to the map."""
    angle = uniform(targets.shape[:-1], generator, targets.device) * 2 * math.pi
    step = config.target_speed * torch.stack((torch.cos(angle), torch.sin(angle)), dim=-1)
    return clip_to_map(targets + step, config)


@torch.compiler.disable
def uniform(
    shape: torch.Size, generator: torch.Generator | None, device: torch.device
) -> torch.Tensor:
    """`torch.rand(shape)` from `generator`, always run eagerly: dynamo cannot trace a
    `torch.Generator`, so a compiled step calls out here and draws what eager draws."""
    return torch.rand(shape, generator=generator, device=device)


def clip_to_map(points: torch.Tensor, config: EnvConfig) -> torch.Tensor:
    return torch.minimum(points.clamp_min(0.0), _map_size(config, points))


def readings(
    positions: torch.Tensor,
    yaw: torch.Tensor,
    targets: torch.Tensor,
    config: EnvConfig,
    in_range: torch.Tensor | None = None,
    count: torch.Tensor | None = None,
) -> torch.Tensor:
    """Each UAV's sensor reading [x/w, y/h, cos psi, sin psi, c/m] `[B, n, 5]`.

    `in_range` `[B, n, m]` is `score_step`'s detection mask for these positions; passing it
    avoids computing every UAV-target distance twice per step. `count` `[B, n]` (SPEC
    §8.1 hook) is a noisy sensor's count c, used as given.
    """
    if count is not None:
        pass
    elif in_range is None:
        count = targets_in_range(positions, targets, config)
    else:
        count = in_range.sum(dim=-1)
    count = count.to(positions.dtype)
    return torch.stack(
        (
            positions[..., 0] / config.width,
            positions[..., 1] / config.height,
            torch.cos(yaw),
            torch.sin(yaw),
            count / targets.shape[-2],
        ),
        dim=-1,
    )


def teammate_order(n: int, device: torch.device) -> torch.Tensor:
    """Row i lists UAV i first, then its teammates in index order `[n, n]`."""
    index = torch.arange(n, device=device)
    others = index.expand(n, n)[~torch.eye(n, dtype=torch.bool, device=device)].view(n, n - 1)
    return torch.cat((index.unsqueeze(-1), others), dim=-1)


def observation_dim(config: EnvConfig, n_targets: int) -> int:
    base = {"paper": 5 * config.n_uavs, "local": 5, "team": 5 * config.n_uavs + n_targets}
    return base[config.obs] + (config.n_uavs if config.agent_id else 0)


def observe(
    positions: torch.Tensor,
    yaw: torch.Tensor,
    targets: torch.Tensor,
    found: torch.Tensor,
    config: EnvConfig,
    order: torch.Tensor,
    in_range: torch.Tensor | None = None,
    count: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-UAV observations `[B, n, obs_dim]` and the global state `[B, 4n + 3m]` (Eq. 4)."""
    batch, n = yaw.shape
    own = readings(positions, yaw, targets, config, in_range, count)
    if config.obs == "local":
        obs = own
    else:
        obs = own[:, order].reshape(batch, n, 5 * n)
        if config.obs == "team":
            flags = found.to(obs.dtype).unsqueeze(-2).expand(batch, n, found.shape[-1])
            obs = torch.cat((obs, flags), dim=-1)
    if config.agent_id:
        eye = torch.eye(n, device=obs.device, dtype=obs.dtype).expand(batch, n, n)
        obs = torch.cat((obs, eye), dim=-1)
    uav_state = own[..., :4].reshape(batch, 4 * n)
    target_state = torch.cat(
        (
            targets[..., 0:1] / config.width,
            targets[..., 1:2] / config.height,
            found.to(positions.dtype).unsqueeze(-1),
        ),
        dim=-1,
    ).reshape(batch, -1)
    return obs, torch.cat((uav_state, target_state), dim=-1)


def state_target_positions(
    state: torch.Tensor, n_uavs: int, width: float, height: float
) -> torch.Tensor:
    """The targets' positions `[*, m, 2]` in map units from global states `[*, 4n + 3m]`:
    the inverse of `observe`'s layout (n UAV blocks of 4, then m target blocks of 3)."""
    targets = state[..., 4 * n_uavs :].unflatten(-1, (-1, 3))
    scale = torch.tensor([width, height], dtype=state.dtype, device=state.device)
    return targets[..., :2] * scale
