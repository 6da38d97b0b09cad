"""Every realism axis is bounded (issue 43, defect 6): comm_delay below t_limit, wind and
gusts within a factor of the UAV speed, obstacles files within a row count; the memory
estimate counts the comms ring buffer and the obstacle terms; every preset and every
committed run config stays valid under the bounds."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from conf.resources import estimate_memory
from envs import ConfigError, EnvConfig
from envs.realism import load_obstacles, parse_obstacles
from tests.conftest import compose_config

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("t_limit", [50, 7])
def test_comm_delay_must_be_below_t_limit(t_limit):
    # t runs 0 .. t_limit - 1 over the observations acted on: a reading made at 0 with
    # delay t_limit - 1 arrives at the last one; with delay t_limit it never arrives.
    EnvConfig.from_kwargs(t_limit=t_limit, comm_delay=t_limit - 1, comm_range=5.0)
    with pytest.raises(ConfigError, match=rf"comm_delay .*\[0, {t_limit - 1}\].*t_limit"):
        EnvConfig.from_kwargs(t_limit=t_limit, comm_delay=t_limit)


def test_the_red_teams_delay_is_refused_before_anything_is_allocated():
    with pytest.raises(ConfigError, match="comm_delay"):
        EnvConfig.from_kwargs(comm_delay=3_000_000)


@pytest.mark.parametrize("field", ["wind_speed", "wind_gust"])
@pytest.mark.parametrize(("speed", "largest"), [(1.0, 2.0), (0.5, 1.0), (2.5, 5.0)])
def test_wind_and_gusts_are_bounded_by_twice_the_uav_speed(field, speed, largest):
    EnvConfig.from_kwargs(speed=speed, **{field: largest})
    with pytest.raises(ConfigError, match=rf"{field} must be in \[0, 2 x speed\]") as raised:
        EnvConfig.from_kwargs(speed=speed, **{field: math.nextafter(largest, math.inf)})
    assert "outweighs the UAV's own flight" in str(raised.value)  # the reason, not just a bound


def test_the_red_teams_wind_is_refused():
    with pytest.raises(ConfigError, match="wind_speed"):
        EnvConfig.from_kwargs(wind_speed=1e9)


def discs_csv(count: int) -> str:
    return "x,y,radius\n" + "10.0,10.0,0.5\n" * count


def test_an_obstacles_file_holds_at_most_ten_thousand_discs():
    assert parse_obstacles(discs_csv(10_000), source="f.csv", width=50, height=50).shape == (
        10_000,
        3,
    )
    with pytest.raises(
        ConfigError, match=r"obstacles_file 'f.csv': 10001 disc rows, at most 10000"
    ):
        parse_obstacles(discs_csv(10_001), source="f.csv", width=50, height=50)


def test_an_oversized_obstacles_file_is_refused_by_the_estimate_before_the_run(tmp_path):
    path = tmp_path / "many.csv"
    path.write_text(discs_csv(10_001))
    with pytest.raises(ConfigError, match=r"obstacles_file .*10001 disc rows"):
        estimate_memory(compose_config("algo=random", f"env.obstacles_file={path}"))


def test_the_estimate_counts_the_comms_ring_buffer():
    def total(delay: int) -> int:
        return estimate_memory(
            compose_config("algo=dqn", "env=comms", f"env.comm_delay={delay}")
        ).total

    # Default budget: 16 training + 20 evaluation + 200 absolute-metric envs, all alive at
    # a run's end. Each holds comm_delay + 1 slots of 3 readings (5 float32 = 20 bytes)
    # and a 3 x 3 bool link matrix, three times (the buffer, the copy a step writes, a
    # partial reset's copy).
    per_slot = 3 * 20 + 3 * 3
    assert total(12) - total(2) == 3 * (16 + 20 + 200) * (12 - 2) * per_slot
    # obs=local has no teammate blocks, so no ring buffer is allocated or counted.
    local = ("algo=dqn", "env=comms", "env.obs=local")
    assert estimate_memory(compose_config(*local, "env.comm_delay=12")).total == (
        estimate_memory(compose_config(*local, "env.comm_delay=2")).total
    )


def test_the_estimate_counts_the_obstacle_terms(tmp_path):
    few, many = tmp_path / "few.csv", tmp_path / "many.csv"
    few.write_text(discs_csv(5))
    many.write_text(discs_csv(105))

    def total(path: Path) -> int:
        return estimate_memory(compose_config("algo=dqn", f"env.obstacles_file={path}")).total

    # 12 float32 temporaries per disc, UAV and env of the largest env (200 absolute-metric
    # episodes > 16 training envs), 3 UAVs, 100 more discs.
    assert total(many) - total(few) == 12 * 4 * 200 * 3 * 100


def test_every_preset_passes_the_bounds_and_the_estimate():
    presets = sorted(p.stem for p in (ROOT / "conf" / "env").glob("*.yaml"))
    assert {"comms", "windy", "obstacles"} <= set(presets)
    for preset in presets:
        cfg = compose_config("algo=dqn", f"env={preset}")
        cfg.validate()
        estimate_memory(cfg)


def test_every_committed_run_config_passes_the_bounds():
    envs: dict[str, dict] = {}
    for path in sorted((ROOT / "results").rglob("config.yaml")):
        loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
        env = yaml.load(path.read_text(), Loader=loader)["env"]
        envs.setdefault(repr(sorted(env.items())), env)
    assert len(envs) > 5, "no committed run configs found"
    for env in envs.values():
        config = EnvConfig(**env)
        config.validate()
        load_obstacles(config)
