"""Reference policies (SPEC §6): registry entries that do not learn.

They anchor every table: `keep_yaw` (the constant action that solves the paper's corner
scenario), `prior_seek` (fly to the listed targets' centroid, or with several clusters
the UAVs dealt among their centroids, `algos.prior_clusters`: what a perfect prior buys)
and `lawnmower` (sweep the map in strips: coverage without a prior).

Each reads ONLY what SPEC §6 allows: the UAV's own reading (the first 5 features of every
observation preset: x/width, y/height, cos yaw, sin yaw, count/m; the count is never
used), the UAV's index (its position in the agent dim), the env config and the targets
file's LISTED positions (`EnvConfig.load_targets`, the prior), never the episode's
actual targets. Every actor is fully batched: observations `[*, n, obs_dim]` with any
leading shape, on any device, no Python loop over envs or UAVs.

`oracle` (SPEC §9) is the one entry that breaks that rule on purpose: prior_seek aimed at
the centroid of the episode's actual targets, read every step from the env's global
"state" (the layout `envs.dynamics.observe` writes; the found flags are not used), so it
follows shifted layouts and drifting targets alike. It is the ceiling of every table,
not a reference: it never sets the normalised score.

Realism axes (SPEC §8): the obstacles file is known map data, so `prior_seek`, `oracle`
and `lawnmower` bend their steering around its discs (`detour_goal`: the bearing to the
goal plus a sideways pull past every disc just ahead). They ignore the other axes: the
own reading is always fresh and exact (position and heading; only the count is noisy,
and it is never used), teammates' blocks are never read, and the wind is corrected by
steering from where the UAV ends up each step.
"""

from __future__ import annotations

import math
from typing import ClassVar

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import InitTracker, TensorDictPrimer, Transform

from algos.base import AlgoConfig, Algorithm
from algos.networks import ACTION_KEY, OBS_KEY
from algos.prior_clusters import ClusterPlan, cluster_plan
from envs.dynamics import YAW_STEP, state_target_positions, wrap_angle
from envs.realism import load_obstacles

KEEP, TURN_LEFT, TURN_RIGHT = 0, 1, 2  # +10 deg is counter-clockwise (envs.dynamics)
KEEP_TOLERANCE = math.radians(5.0)
"""Keep the yaw when the bearing to the goal is within this (half a turn step)."""
ORBIT_RADIUS = 2.0
"""prior_seek: within this distance of its goal a UAV turns +10 deg every step."""
WAYPOINT_KEY = ("agents", "waypoint")
"""lawnmower memory: how many waypoints the UAV has reached this episode `[*, n]`."""
START_KEY = ("agents", "sweep_start")
"""lawnmower memory: which sweep corner it started from (2*lane_side + end) `[*, n]`."""
IS_INIT_KEY = "is_init"
STATE_KEY = "state"
DETOUR_RANGE = 4.0
"""detour_goal: a disc whose edge is nearer than this, ahead of the UAV, bends its course."""
DETOUR_GAIN = 2.0
"""detour_goal: weight of the sideways pull at the disc's edge (falls to 0 at DETOUR_RANGE)."""


def own_pose(observation: torch.Tensor, width: float, height: float):
    """Position `[*, n, 2]` and yaw `[*, n]` from the UAV's own reading (features 0..3)."""
    scale = torch.tensor([width, height], dtype=observation.dtype, device=observation.device)
    position = observation[..., :2] * scale
    yaw = torch.atan2(observation[..., 3], observation[..., 2])
    return position, yaw


def steer(position: torch.Tensor, yaw: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """The action `[*, n]` whose new yaw is closest to the bearing to `goal` `[*, n, 2]`.

    Keep the yaw when the bearing is within 5 degrees (then no turn gets closer), else
    turn 10 degrees towards it: +10 (action 1) when the goal is counter-clockwise.
    """
    delta = goal - position
    error = wrap_angle(torch.atan2(delta[..., 1], delta[..., 0]) - yaw)
    turn = torch.where(error > 0, TURN_LEFT, TURN_RIGHT)
    return torch.where(error.abs() <= KEEP_TOLERANCE, KEEP, turn)


def detour_goal(position: torch.Tensor, goal: torch.Tensor, discs: torch.Tensor | None):
    """A steering point `[*, n, 2]` that leads to `goal` around the known discs `[K, 3]`.

    The unit bearing to the goal gains, for every disc ahead of the UAV (its centre on the
    goal's side and nearer than the goal) whose edge is within DETOUR_RANGE, a pull along
    the disc's tangent on the goal's side, of weight DETOUR_GAIN * (1 - edge/DETOUR_RANGE).
    The env's own potential field still pushes out of a disc; this only avoids aiming in.
    Without discs the goal is returned unchanged.
    """
    if discs is None:
        return goal
    discs = discs.to(position)
    to_goal = goal - position
    goal_distance = torch.linalg.vector_norm(to_goal, dim=-1, keepdim=True)
    bearing = to_goal / goal_distance.clamp_min(1e-6)  # [*, n, 2]
    from_centre = position.unsqueeze(-2) - discs[:, :2]  # [*, n, K, 2]
    centre_distance = torch.linalg.vector_norm(from_centre, dim=-1)
    edge = (centre_distance - discs[:, 2]).clamp_min(0.0)
    outward = from_centre / centre_distance.clamp_min(1e-6).unsqueeze(-1)
    ahead = (outward * bearing.unsqueeze(-2)).sum(-1) < 0  # the centre lies towards the goal
    ahead &= centre_distance < goal_distance + discs[:, 2]
    tangent = torch.stack((-outward[..., 1], outward[..., 0]), dim=-1)
    side = torch.where((tangent * bearing.unsqueeze(-2)).sum(-1, keepdim=True) < 0, -1.0, 1.0)
    weight = DETOUR_GAIN * (1 - edge / DETOUR_RANGE)
    weight = torch.where(ahead & (edge < DETOUR_RANGE), weight, torch.zeros_like(weight))
    course = bearing + (weight.unsqueeze(-1) * side * tangent).sum(dim=-2)
    return position + course


class ReferenceActor(TensorDictModuleBase):
    """Base of the reference actors: observation in, ("agents", "action") out."""

    def __init__(self, width: float, height: float):
        super().__init__()
        self.width, self.height = float(width), float(height)
        self.in_keys = [OBS_KEY]
        self.out_keys = [ACTION_KEY]
        self.register_buffer("discs", None)  # known no-fly discs [K, 3] (SPEC §8.4)

    def pose(self, tensordict: TensorDictBase):
        return own_pose(tensordict.get(OBS_KEY), self.width, self.height)

    def avoiding(self, discs: torch.Tensor | None) -> ReferenceActor:
        """Steer around `discs` `[K, 3]` (None: no obstacles); returns self."""
        self.discs = discs
        return self

    def steer_to(self, position, yaw, goal) -> torch.Tensor:
        return steer(position, yaw, detour_goal(position, goal, self.discs))


class KeepYawActor(ReferenceActor):
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        observation = tensordict.get(OBS_KEY)
        action = torch.zeros(observation.shape[:-1], dtype=torch.int64, device=observation.device)
        tensordict.set(ACTION_KEY, action)
        return tensordict


def seek(
    position: torch.Tensor,
    yaw: torch.Tensor,
    goal: torch.Tensor,
    discs: torch.Tensor | None = None,
) -> torch.Tensor:
    """prior_seek's rule: steer to `goal` `[*, n, 2]`, orbit (+10 deg) within ORBIT_RADIUS;
    around the known `discs` (SPEC §8.4) when given."""
    near = torch.linalg.vector_norm(goal - position, dim=-1) < ORBIT_RADIUS
    return torch.where(near, TURN_LEFT, steer(position, yaw, detour_goal(position, goal, discs)))


class PriorSeekActor(ReferenceActor):
    """UAV i flies to its goal on a 3-unit ring around its listed cluster, then orbits."""

    def __init__(self, goals: torch.Tensor, width: float, height: float):
        super().__init__(width, height)
        self.register_buffer("goals", goals)  # [n, 2]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        position, yaw = self.pose(tensordict)
        tensordict.set(ACTION_KEY, seek(position, yaw, self.goals.to(position), self.discs))
        return tensordict


class OracleActor(ReferenceActor):
    """prior_seek around the centroids of the episode's actual targets (from "state")."""

    def __init__(self, plan: ClusterPlan, width: float, height: float):
        super().__init__(width, height)
        self.plan = plan  # the clusters of the listed targets, and each UAV's ring slot
        self.in_keys = [OBS_KEY, STATE_KEY]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        position, yaw = self.pose(tensordict)
        n_uavs = self.plan.assignment.shape[0]
        targets = state_target_positions(  # [*, m, 2]
            tensordict.get(STATE_KEY), n_uavs, self.width, self.height
        )
        goal = self.plan.goals(targets)  # [*, n, 2]
        tensordict.set(ACTION_KEY, seek(position, yaw, goal, self.discs))
        return tensordict


def turning_radius(speed: float) -> float:
    """Circumradius of the polygon flown at one +10 deg turn per step: ~5.74 at speed 1."""
    return speed / (2 * math.sin(YAW_STEP / 2))


class LawnmowerActor(ReferenceActor):
    """Boustrophedon sweep of strip i by UAV i, with a waypoint counter as memory.

    Waypoints are the lane ends `(lane_x, margin)` and `(lane_x, height - margin)`. At
    episode start (`is_init`, or no memory in the input) a UAV picks the sweep corner
    (first or last lane, bottom or top end) nearest to it and resets its counter; it
    then flies lane after lane, alternating ends, and sweeps back in reverse lane order
    after the last lane (a single lane is flown end to end and back). A waypoint counts
    as reached within `accept_radius`, larger than the turning radius: pursuit of a
    point inside the turning circle circles it forever, but passes within the turning
    radius of it on every turn.

    Reads `("agents", "waypoint")` and `("agents", "sweep_start")` `[*, n]` and writes
    their next values under `("next", ...)`, like a recurrent state, so TorchRL's
    collector and `env.rollout` carry them (see `Lawnmower.env_transforms`).
    """

    def __init__(
        self, lanes: torch.Tensor, ends: torch.Tensor, accept_radius: float, width, height
    ):
        super().__init__(width, height)
        self.register_buffer("lanes", lanes)  # [n, k] lane x-centres of each UAV's strip
        self.register_buffer("ends", ends)  # [2] lane-end y: bottom, top
        self.accept_radius = float(accept_radius)
        self.n_lanes = lanes.shape[-1]
        self.in_keys = [OBS_KEY, IS_INIT_KEY, WAYPOINT_KEY, START_KEY]
        self.out_keys = [ACTION_KEY, ("next", *WAYPOINT_KEY), ("next", *START_KEY)]

    @property
    def period(self) -> int:
        """Waypoints before the sweep pattern repeats (the counter is kept modulo this)."""
        return 2 if self.n_lanes == 1 else 4 * (self.n_lanes - 1)

    def waypoint(self, counter: torch.Tensor, start: torch.Tensor) -> torch.Tensor:
        """Waypoint `[*, n, 2]` number `counter` of a sweep begun at corner `start`."""
        k = self.n_lanes
        lane_side, first_end = start // 2, start % 2
        if k == 1:
            lane = torch.zeros_like(counter)
            end = first_end ^ (counter % 2)
        else:
            visit, phase = counter // 2, counter % 2  # lane visit; entry (0) or exit (1)
            cycle = visit % (2 * (k - 1))  # triangle wave 0, 1, .., k-1, .., 1, 0, 1, ..
            lane = torch.where(cycle < k, cycle, 2 * (k - 1) - cycle)
            lane = torch.where(lane_side == 1, k - 1 - lane, lane)
            # A visit enters at the end where the previous one left: ends alternate.
            end = first_end ^ ((visit + phase) % 2)
        lanes = self.lanes.to(counter.device).expand(*counter.shape, k)
        x = lanes.gather(-1, lane.unsqueeze(-1)).squeeze(-1)
        return torch.stack((x, self.ends.to(counter.device)[end]), dim=-1)

    def nearest_start(self, position: torch.Tensor) -> torch.Tensor:
        """Sweep corner `[*, n]` nearest to each UAV: 2*lane_side + end."""
        lanes, ends = self.lanes.to(position), self.ends.to(position)
        x = torch.stack((lanes[:, 0], lanes[:, -1]), dim=-1).repeat_interleave(2, dim=-1)
        y = ends.repeat(2).expand_as(x)
        corners = torch.stack((x, y), dim=-1)  # [n, 4, 2]: first/last lane x bottom/top
        distance = torch.linalg.vector_norm(position.unsqueeze(-2) - corners, dim=-1)
        return distance.argmin(dim=-1)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        position, yaw = self.pose(tensordict)
        lead = yaw.shape  # [*, n]
        counter = tensordict.get(WAYPOINT_KEY, None)
        start = tensordict.get(START_KEY, None)
        if counter is None or start is None:  # no memory given: every row starts afresh
            fresh = torch.ones(lead, dtype=torch.bool, device=yaw.device)
            counter = start = torch.zeros(lead, dtype=torch.int64, device=yaw.device)
        else:
            is_init = tensordict.get(IS_INIT_KEY, None)
            if is_init is None:
                fresh = torch.zeros(lead, dtype=torch.bool, device=yaw.device)
            else:  # [*, 1] at the env's batch shape -> one flag per UAV
                fresh = is_init.reshape(*lead[:-1], 1).expand(lead)
        counter = torch.where(fresh, 0, counter.long())
        start = torch.where(fresh, self.nearest_start(position), start.long())
        goal = self.waypoint(counter, start).to(position)
        reached = torch.linalg.vector_norm(goal - position, dim=-1) < self.accept_radius
        counter = torch.where(reached, (counter + 1) % self.period, counter)
        goal = self.waypoint(counter, start).to(position)
        tensordict.set(ACTION_KEY, self.steer_to(position, yaw, goal))
        tensordict.set(("next", *WAYPOINT_KEY), counter)
        tensordict.set(("next", *START_KEY), start)
        return tensordict


def lawnmower_plan(config, n: int) -> tuple[torch.Tensor, torch.Tensor, float]:
    """(lane x-centres `[n, k]`, lane-end y `[2]`, accept radius) for the env config.

    - Strip i is `[i*w/n, (i+1)*w/n]`; it gets `k = max(1, round(w / n / (2*r)))` lanes
      (r = sensor_range), evenly spaced, so lanes are as close to 2r apart as a whole
      number of lanes allows (50 x 50, r = 7.5: 1 lane per strip for n = 3, 4, 5).
    - Lane ends sit `margin = min(r / 2, h / 4)` from the bottom and top edges: a UAV
      turning there (radius ~5.7, starting accept_radius before the end) stays inside the
      map and still sees targets on the edge.
    - accept_radius = turning radius + speed / 2 (~6.2 at speed 1).
    """
    r, width, height = config.sensor_range, config.width, config.height
    strip = width / n
    k = max(1, round(strip / (2 * r)))
    offsets = (torch.arange(k, dtype=torch.float32) + 0.5) * strip / k
    lanes = torch.arange(n, dtype=torch.float32).unsqueeze(-1) * strip + offsets
    margin = min(r / 2, height / 4)
    ends = torch.tensor([margin, height - margin], dtype=torch.float32)
    return lanes, ends, turning_radius(config.speed) + config.speed / 2


class ReferencePolicy(Algorithm):
    """A registry entry that does not learn: no network, no exploration, no loss."""

    config_class = AlgoConfig
    learns = False
    reference: ClassVar[bool] = True
    """A hand-written reference of SPEC §6, not a method under test."""

    def __init__(self, config, env):
        super().__init__(config, env)
        self.env_config = env.config
        listed, _ = env.config.load_targets()  # the prior: listed positions only
        self.listed_targets = listed
        # prior_seek and oracle: the prior's clusters (one for Table 3), UAVs dealt to them
        self.plan = cluster_plan(listed, self.n_agents, link_distance=2 * env.config.sensor_range)
        self.discs = load_obstacles(env.config)  # known map data (SPEC §8.4), or None

    def make_network(self):
        raise TypeError(f"the {self.name} reference policy has no network")


class KeepYaw(ReferencePolicy):
    name = "keep_yaw"
    display_name = "Keep yaw (ref.)"
    colour = "#7F7F7F"

    def make_actor(self):
        return KeepYawActor(self.env_config.width, self.env_config.height)


class PriorSeek(ReferencePolicy):
    name = "prior_seek"
    display_name = "Prior seek (ref.)"
    colour = "#8C564B"

    def make_actor(self):
        goals = self.plan.goals(self.listed_targets.to(torch.float32))
        actor = PriorSeekActor(goals, self.env_config.width, self.env_config.height)
        return actor.avoiding(self.discs)


class Oracle(ReferencePolicy):
    """The ceiling (SPEC §9): prior_seek aimed at the episode's true target centroid."""

    name = "oracle"
    display_name = "Oracle"
    colour = "#9467BD"
    reference = False  # it reads the true targets: never the top of the normalised score
    ceiling = True

    def make_actor(self):
        actor = OracleActor(self.plan, self.env_config.width, self.env_config.height)
        return actor.avoiding(self.discs)


class Lawnmower(ReferencePolicy):
    name = "lawnmower"
    display_name = "Lawnmower (ref.)"
    colour = "#BCBD22"

    def make_actor(self):
        lanes, ends, accept = lawnmower_plan(self.env_config, self.n_agents)
        actor = LawnmowerActor(lanes, ends, accept, self.env_config.width, self.env_config.height)
        return actor.avoiding(self.discs)

    def env_transforms(self) -> list[Transform]:
        """Episode-start flags and the per-UAV sweep memory, reset to 0 at every reset."""
        counter = Unbounded((self.n_agents,), dtype=torch.int64)
        memory = {WAYPOINT_KEY[-1]: counter, START_KEY[-1]: counter.clone()}
        primer = TensorDictPrimer(
            Composite({"agents": Composite(memory, shape=(self.n_agents,))}), expand_specs=True
        )
        return [InitTracker(), primer]


REFERENCE_POLICIES = (KeepYaw, PriorSeek, Lawnmower)
"""SPEC §6's references; `Oracle` shares their machinery but is not one."""
