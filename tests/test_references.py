"""Reference policies (SPEC §6): steering rule, shapes, what they read, what they achieve.

Behaviour thresholds were measured on these fixed seeds (300 episodes each):
keep_yaw 15.00 on the paper scenario; prior_seek 14.96-15.00 on search; lawnmower
beats random by 3.3-4.9 targets on search for n = 3, 4, 5 (seeds 0-3), and on shifted
layouts beats random by 3.5-5.0 and prior_seek by 1.7-3.5 (n = 3, 5, seeds 0-3), so the
tests assert margins of 3 and 1.
"""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from algos import AlgoConfig, get_algorithm
from algos.references import (
    KEEP,
    START_KEY,
    TURN_LEFT,
    TURN_RIGHT,
    WAYPOINT_KEY,
    LawnmowerActor,
    lawnmower_plan,
    steer,
    turning_radius,
)
from algos.training.components import with_transforms
from algos.training.evaluation import evaluate
from envs import EnvConfig, UAVSearchEnv

REFERENCES = ("keep_yaw", "prior_seek", "lawnmower")
ACTION = ("agents", "action")
OBS = ("agents", "observation")


def build(name: str, num_envs: int = 8, seed: int = 0, **env_kwargs):
    """(algorithm, env with the algorithm's transforms, as the trainer builds them)."""
    base = UAVSearchEnv(num_envs=num_envs, seed=seed, **env_kwargs)
    algo = get_algorithm(name)(AlgoConfig(name=name), base)
    return algo, with_transforms(base, algo)


def base_of(env):
    return getattr(env, "base_env", env)


def score(name: str, episodes: int = 300, seed: int = 0, **env_kwargs) -> dict:
    algo, env = build(name, num_envs=episodes, seed=seed, **env_kwargs)
    torch.manual_seed(seed)  # the random policy draws from torch's global RNG
    return evaluate(algo.make_actor(), env, seed, base_of(env).config.t_limit)


def reading(x, y, yaw_deg, width=50.0, height=50.0) -> torch.Tensor:
    """One UAV's own reading [x/w, y/h, cos, sin, count]."""
    yaw = math.radians(yaw_deg)
    return torch.tensor([x / width, y / height, math.cos(yaw), math.sin(yaw), 0.0])


# -- registry entries ---------------------------------------------------------------------
@pytest.mark.parametrize("name", REFERENCES)
def test_references_are_non_learning_registry_entries(name):
    algo, _ = build(name)
    assert algo.learns is False and algo.reference is True
    with pytest.raises(TypeError, match="no network"):
        algo.make_network()
    assert not list(algo.make_actor().parameters())


# -- the steering rule on hand-computed cases ----------------------------------------------
def test_steer_turns_towards_the_goal_and_keeps_yaw_within_5_degrees():
    origin = torch.zeros(1, 2)
    east = torch.zeros(1)

    def act(goal_deg: float, distance: float = 10.0) -> int:
        angle = math.radians(goal_deg)
        goal = torch.tensor([[distance * math.cos(angle), distance * math.sin(angle)]])
        return steer(origin, east, goal).item()

    assert act(90) == TURN_LEFT  # heading east, goal north: +10 deg (counter-clockwise)
    assert act(-90) == TURN_RIGHT
    assert act(4.9) == KEEP and act(-4.9) == KEEP and act(0) == KEEP
    assert act(5.1) == TURN_LEFT and act(-5.1) == TURN_RIGHT
    assert act(179) == TURN_LEFT and act(-179) == TURN_RIGHT  # the short way round
    # Across the +-pi seam: heading 175 deg, goal at -175 deg is 10 deg counter-clockwise.
    goal = torch.tensor([[math.cos(math.radians(-175)), math.sin(math.radians(-175))]])
    assert steer(origin, torch.tensor([math.radians(175)]), goal).item() == TURN_LEFT


def test_steer_picks_the_action_whose_new_yaw_is_closest_to_the_bearing():
    generator = torch.Generator().manual_seed(0)
    position = torch.rand(2000, 2, generator=generator) * 50
    goal = torch.rand(2000, 2, generator=generator) * 50
    yaw = (torch.rand(2000, generator=generator) * 2 - 1) * math.pi
    delta = goal - position
    bearing = torch.atan2(delta[:, 1], delta[:, 0])
    new_yaw = yaw.unsqueeze(-1) + torch.tensor([0.0, math.pi / 18, -math.pi / 18])
    error = torch.remainder(bearing.unsqueeze(-1) - new_yaw + math.pi, 2 * math.pi) - math.pi
    best = error.abs().argmin(dim=-1)
    clear = error.abs().sort(dim=-1).values.diff(dim=-1)[:, 0] > 1e-4  # no near-ties
    assert torch.equal(steer(position, yaw, goal)[clear], best[clear])


def test_prior_seek_goes_to_its_goal_then_orbits_within_2_units():
    algo, _ = build("prior_seek", n_uavs=4)
    actor = algo.make_actor()
    goals = actor.goals  # [4, 2]: 3 units from the listed centroid at 2*pi*i/4
    listed, _ = EnvConfig().load_targets()
    centroid = listed.mean(dim=0)
    torch.testing.assert_close(
        torch.linalg.vector_norm(goals - centroid, dim=-1), torch.full((4,), 3.0)
    )
    torch.testing.assert_close(goals[1] - centroid, torch.tensor([0.0, 3.0]), atol=1e-5, rtol=0)
    # UAV 0 sits 1.5 units from its goal heading straight at it: it orbits (+10 deg).
    # UAV 1 is 10 units due south of its goal heading east: it turns left towards it.
    # UAV 2 is 10 units due east of its goal heading west (at it): it keeps its yaw.
    # UAV 3 is 2.5 units east of its goal heading north: it turns left.
    g = goals.tolist()
    obs = torch.stack(
        (
            reading(g[0][0] - 1.5, g[0][1], 0),
            reading(g[1][0], g[1][1] - 10, 0),
            reading(g[2][0] + 10, g[2][1], 180),
            reading(g[3][0] + 2.5, g[3][1], 90),
        )
    )
    td = actor(TensorDict({OBS: obs.unsqueeze(0)}, batch_size=[1]))
    assert td[ACTION].tolist() == [[TURN_LEFT, TURN_LEFT, KEEP, TURN_LEFT]]
    obs[0, :2] = torch.tensor([g[0][0] - 2.5, g[0][1]]) / 50  # outside the orbit radius
    td = actor(TensorDict({OBS: obs.unsqueeze(0)}, batch_size=[1]))
    assert td[ACTION][0, 0].item() == KEEP


def test_prior_seek_reads_the_listed_targets_of_the_targets_file(tmp_path):
    path = tmp_path / "targets.csv"
    # one cluster (every pair closer than twice the sensor range), centroid (15, 13.33)
    path.write_text("id,determinate,x,y\n1,true,10,10\n2,false,20,10\n3,true,15,20\n")
    algo, _ = build("prior_seek", n_uavs=2, targets_file=str(path))
    expected = torch.tensor([[15.0 + 3.0, 40 / 3], [15.0 - 3.0, 40 / 3]])
    torch.testing.assert_close(algo.make_actor().goals, expected, atol=1e-5, rtol=0)


# -- lawnmower plan --------------------------------------------------------------------------
def test_lawnmower_lanes_are_about_two_sensor_ranges_apart():
    cfg = EnvConfig()
    for n in (3, 4, 5):  # strips of 16.7, 12.5, 10 on 50 x 50: one centre lane each
        lanes, ends, accept = lawnmower_plan(cfg, n)
        strip = 50.0 / n
        torch.testing.assert_close(lanes[:, 0], (torch.arange(n) + 0.5) * strip)
    lanes, ends, accept = lawnmower_plan(cfg, 1)  # 50 wide: 3 lanes 16.7 apart (2r = 15)
    torch.testing.assert_close(lanes, torch.tensor([[50 / 6, 25.0, 250 / 6]]))
    torch.testing.assert_close(ends, torch.tensor([3.75, 46.25]))
    assert turning_radius(1.0) == pytest.approx(5.737, abs=1e-3) and accept > 5.737


def test_lawnmower_waypoints_are_boustrophedon_from_the_nearest_corner():
    lanes, ends, accept = lawnmower_plan(EnvConfig(), 1)  # 3 lanes
    actor = LawnmowerActor(lanes, ends, accept, 50.0, 50.0)
    x, (bottom, top) = lanes[0].tolist(), ends.tolist()

    def path(start: int) -> list[tuple[float, float]]:
        counter = torch.arange(10).unsqueeze(-1)  # [10, 1]: waypoints 0..9 of the one UAV
        points = actor.waypoint(counter, torch.full_like(counter, start))
        return [tuple(round(v, 3) for v in p) for p in points[:, 0].tolist()]

    def rounded(points):
        return [tuple(round(v, 3) for v in p) for p in points]

    lane = [(x[0], bottom), (x[0], top), (x[1], top), (x[1], bottom), (x[2], bottom)]
    lane += [(x[2], top), (x[1], top), (x[1], bottom), (x[0], bottom), (x[0], top)]
    assert path(0) == rounded(lane)  # first lane, bottom end
    assert path(3)[:4] == rounded([(x[2], top), (x[2], bottom), (x[1], bottom), (x[1], top)])
    # Nearest corner: a UAV near the top right starts at (last lane, top) = 3.
    position = torch.tensor([[[48.0, 49.0]], [[1.0, 1.0]], [[2.0, 45.0]]])
    assert actor.nearest_start(position).squeeze(-1).tolist() == [3, 0, 1]


def test_single_lane_is_flown_end_to_end_and_back():
    lanes, ends, accept = lawnmower_plan(EnvConfig(), 4)
    actor = LawnmowerActor(lanes, ends, accept, 50.0, 50.0)
    counter = torch.arange(4).expand(4, 4).T.contiguous()  # [4 steps, 4 UAVs]
    points = actor.waypoint(counter, torch.ones_like(counter))  # start at the top end
    torch.testing.assert_close(points[:, 2, 1], torch.tensor([46.25, 3.75, 46.25, 3.75]))
    torch.testing.assert_close(points[:, 2, 0], torch.full((4,), 31.25))


# -- batching, presets, what they read ----------------------------------------------------
@pytest.mark.parametrize("name", REFERENCES)
def test_actions_batched_over_any_leading_shape(name):
    algo, env = build(name, num_envs=6, n_uavs=4, spawn="random")
    actor = algo.make_actor()
    rollout = env.rollout(12, actor, break_when_any_done=False)  # [B, T]
    assert rollout[ACTION].shape == (6, 12, 4)
    replay = actor(rollout.exclude(ACTION, "next").clone())  # [B, T, n] in one call
    assert replay[ACTION].shape == (6, 12, 4)
    assert torch.equal(replay[ACTION], rollout[ACTION])
    flat = actor(rollout.exclude(ACTION, "next").reshape(-1))
    assert torch.equal(flat[ACTION], rollout[ACTION].reshape(-1, 4))
    if name == "lawnmower":
        next_counter = rollout.get(("next", *WAYPOINT_KEY))
        assert torch.equal(replay.get(("next", *WAYPOINT_KEY)), next_counter)


@pytest.mark.parametrize("name", REFERENCES)
def test_only_the_own_reading_matters_not_the_obs_preset(name):
    actions = []
    for preset in ({"obs": "paper"}, {"obs": "local"}, {"obs": "team", "agent_id": True}):
        algo, env = build(name, num_envs=16, n_uavs=3, spawn="random", **preset)
        actions.append(env.rollout(50, algo.make_actor(), break_when_any_done=False)[ACTION])
    assert torch.equal(actions[0], actions[1]) and torch.equal(actions[0], actions[2])


@pytest.mark.parametrize("name", REFERENCES)
def test_actions_do_not_depend_on_the_episodes_actual_targets(name):
    """Same spawn, targets mirrored to the far corner in one copy: same actions.

    Compared in each row up to its first episode end in either copy (after it, the
    copies reset at different steps and draw different spawns).
    """
    runs = []
    for move in (False, True):
        algo, env = build(name, num_envs=32, n_uavs=3, spawn="random", t_limit=40)
        td = env.reset()
        if move:
            targets = base_of(env).world["targets"]
            td.update(base_of(env).set_world(targets=(50.0 - targets).clamp(0, 50)))
        actor = algo.make_actor()
        runs.append(
            env.rollout(40, actor, auto_reset=False, tensordict=td, break_when_any_done=False)
        )
    first, moved = runs
    done = (first[("next", "done")] | moved[("next", "done")]).squeeze(-1).long()
    same_episode = (done.cumsum(dim=-1) - done) == 0  # [B, T], up to the first end
    assert same_episode.sum() >= 32 * 10
    counts = first[OBS][..., 4][same_episode], moved[OBS][..., 4][same_episode]
    assert not torch.equal(*counts)  # the UAVs did see different targets
    assert torch.equal(first[ACTION][same_episode], moved[ACTION][same_episode])


# -- lawnmower memory -------------------------------------------------------------------------
def test_lawnmower_memory_is_carried_and_reset_at_episode_start():
    algo, env = build("lawnmower", num_envs=16, n_uavs=3, spawn="random", t_limit=20)
    actor = algo.make_actor()
    rollout = env.rollout(60, actor, break_when_any_done=False)  # 3+ episodes per row
    counter, start = rollout.get(WAYPOINT_KEY), rollout.get(START_KEY)
    is_init = rollout.get("is_init").squeeze(-1)  # [B, T]
    assert is_init[:, 0].all() and is_init[:, 1:].any()  # later episodes start too
    assert (counter[is_init] == 0).all() and (start[is_init] == 0).all()  # primer reset
    carried = rollout.get(("next", *WAYPOINT_KEY))[:, :-1]
    assert torch.equal(counter[:, 1:][~is_init[:, 1:]], carried[~is_init[:, 1:]])
    assert counter.max() >= 1  # waypoints are reached, so the memory does something
    # A reset row starts afresh whatever the stale memory says.
    td = env.reset()
    fresh = actor(td.clone())
    td.set(WAYPOINT_KEY, torch.full_like(td.get(WAYPOINT_KEY), 3))
    td.set(START_KEY, torch.full_like(td.get(START_KEY), 2))
    stale = actor(td.clone())
    assert torch.equal(stale[ACTION], fresh[ACTION])
    assert torch.equal(stale.get(("next", *START_KEY)), fresh.get(("next", *START_KEY)))
    td.set("is_init", torch.zeros_like(td.get("is_init")))
    assert not torch.equal(actor(td)[("next", *START_KEY)], fresh[("next", *START_KEY)])


def test_lawnmower_memory_survives_the_trainers_collector():
    from algos.training.components import make_collector

    algo, env = build("lawnmower", num_envs=4, n_uavs=3, spawn="random")
    collector = make_collector(env, algo.make_actor(), 4 * 50, 2, "cpu")
    for batch in collector:
        assert batch.get("is_init")[:, 0].all()
        assert batch.get(WAYPOINT_KEY).max() >= 1
    collector.shutdown()


# -- what they achieve (fixed seeds, 300 episodes) --------------------------------------------
@pytest.mark.parametrize("n_uavs", [3, 4, 5])
def test_keep_yaw_finds_all_targets_in_the_paper_scenario(n_uavs):
    metrics = score("keep_yaw", episodes=200, n_uavs=n_uavs)
    assert metrics["targets_found"] == 15.0 and metrics["success_rate"] == 1.0


@pytest.mark.parametrize("n_uavs", [3, 5])
def test_prior_seek_finds_the_prior_from_a_random_spawn(n_uavs):
    assert score("prior_seek", n_uavs=n_uavs, spawn="random")["targets_found"] >= 14.5


@pytest.mark.parametrize("n_uavs", [3, 5])
def test_lawnmower_beats_random_on_search(n_uavs):
    lawnmower = score("lawnmower", n_uavs=n_uavs, spawn="random")["targets_found"]
    random = score("random", n_uavs=n_uavs, spawn="random")["targets_found"]
    assert lawnmower >= random + 3.0


@pytest.mark.parametrize("n_uavs", [3, 5])
def test_lawnmower_beats_prior_seek_and_random_on_shifted_layouts(n_uavs):
    kwargs = {"n_uavs": n_uavs, "spawn": "random", "layout": "shifted"}
    lawnmower = score("lawnmower", **kwargs)["targets_found"]
    assert lawnmower >= score("random", **kwargs)["targets_found"] + 3.0
    assert lawnmower >= score("prior_seek", **kwargs)["targets_found"] + 1.0


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("name", REFERENCES)
def test_actors_run_on_cuda(name):
    algo, env = build(name, num_envs=8, n_uavs=3, spawn="random", device="cuda")
    rollout = env.rollout(20, algo.make_actor().to("cuda"), break_when_any_done=False)
    assert rollout[ACTION].device.type == "cuda"
