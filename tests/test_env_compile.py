"""The compiled env (`compile_env=true`, TorchRL's `EnvBase.compile`) against the eager one.

For the same seed and actions, every scenario, layout and observation preset: discrete
outcomes (found, collisions, out of bounds, done, resets) identical and floats within
`FLOAT_TOL` over full episodes with partial and full resets; after warm-up no step,
partial reset or `_reset` mask recompiles; the step itself has no graph break.
Compiling costs seconds per config: each config is compiled once, on a small batch, and
the module is one xdist group (one worker holds the compiles).
"""

from __future__ import annotations

import pytest
import torch
import torch._dynamo
import yaml
from omegaconf import OmegaConf
from tensordict import TensorDictBase
from torch._dynamo.utils import counters
from torchrl.envs import EnvBase, TransformedEnv

from algos.base import AlgoConfig
from algos.registry import get_algorithm
from algos.training import trainer
from algos.training.components import ENV_COMPILE, with_transforms
from algos.training.evaluation import greedy_rollout
from conf.run_identity import fingerprint, folder_variant
from envs import UAVSearchEnv
from envs.uav_search import INDUCTOR_OPTIONS
from tests.conftest import compose_config

pytestmark = pytest.mark.xdist_group("compiled_env")

BATCH, N_UAVS, SEED = 12, 3, 7
T_LIMIT = 50
# Rows start at staggered step counts, so episodes end at different steps: partial resets.
STAGGER = torch.tensor([0, 0, 0, 10, 10, 20, 20, 20, 30, 40, 45, 49])
FLOAT_TOL = {"atol": 1e-5, "rtol": 1e-5}
"""|compiled - eager| <= atol + rtol * |eager| on every float output: inductor fuses the
float32 math differently from ATen (and runs it as scalar C++, `INDUCTOR_OPTIONS`).
Measured (5 seeds x 150 steps x 64 envs x 4 UAVs per config): observations and state
within 1.9e-6, rewards within 2.4e-4 per UAV and 4.9e-4 for the team and episode sums
(values in the hundreds)."""
CONFIGS = {
    "paper": {"spawn": "corner", "layout": "fixed"},
    "search-local": {"spawn": "random", "layout": "fixed", "obs": "local"},
    "unknown-team-id": {"spawn": "random", "layout": "shifted", "obs": "team", "agent_id": True},
    "dynamic": {"spawn": "random", "layout": "fixed", "target_speed": 0.3},
    "uniform-edge": {"spawn": "edge", "layout": "uniform"},
}


def actions(steps: int) -> torch.Tensor:
    generator = torch.Generator().manual_seed(SEED)
    return torch.randint(0, 3, (steps, BATCH, N_UAVS), generator=generator)


def play(env: UAVSearchEnv, steps: int, start_t: torch.Tensor | int = STAGGER) -> list:
    """`steps` of step_and_maybe_reset from a fresh reset whose rows start at step
    `start_t`; [next, reset tensordict] per step."""
    env.set_seed(SEED)
    tensordict = env.reset()
    env.set_world(t=start_t)
    out = []
    for action in actions(steps):
        tensordict.set(("agents", "action"), action)
        stepped, tensordict = env.step_and_maybe_reset(tensordict)
        out.append(stepped.get("next").clone())
        out.append(tensordict.exclude(("agents", "action")).clone())
    return out


def build(name: str) -> tuple[UAVSearchEnv, UAVSearchEnv]:
    """(eager env, compiled env) of config `name`, from an empty dynamo cache: a training
    process compiles one config (`Cell.start` resets the cache for each run)."""
    torch._dynamo.reset()
    make = {"num_envs": BATCH, "n_uavs": N_UAVS, "seed": SEED, **CONFIGS[name]}
    return UAVSearchEnv(**make), UAVSearchEnv(**make, compile=ENV_COMPILE)


def compare(eager: list[TensorDictBase], compiled: list[TensorDictBase]) -> float:
    """Assert discrete leaves equal and float leaves close; return the largest float gap."""
    worst = 0.0
    for step, (a, b) in enumerate(zip(eager, compiled, strict=True)):
        assert set(a.keys(True, True)) == set(b.keys(True, True)), step
        for key in a.keys(True, True):
            x, y = a.get(key), b.get(key)
            if x.is_floating_point():
                gap = (x - y).abs().max().item() if x.numel() else 0.0
                assert torch.allclose(y, x, **FLOAT_TOL), (step, key, gap)
                worst = max(worst, gap)
            else:
                assert torch.equal(x, y), (step, key)
    return worst


@pytest.mark.parametrize("name", list(CONFIGS))
def test_compiled_equals_eager_over_full_episodes_and_never_recompiles(name):
    eager_env, compiled_env = build(name)
    steps = 2 * T_LIMIT + 10
    eager = play(eager_env, steps)
    compare(eager, play(compiled_env, steps))  # compiles, then partial resets
    done = [td.get("done").reshape(-1) for td in eager[0::2]]
    assert sum(bool(d.any()) for d in done) >= 6  # episodes ended at several steps
    assert len({tuple(d.tolist()) for d in done if d.any()}) >= 4  # different masks
    # Every row truncates at the first step: the full-reset path.
    full = play(eager_env, T_LIMIT + 2, start_t=T_LIMIT - 1)
    assert bool(full[0].get("done").all())
    compare(full, play(compiled_env, T_LIMIT + 2, start_t=T_LIMIT - 1))
    # Warmed up: new masks, full resets and reset() calls compile nothing more.
    before = dict(counters["stats"])
    with torch._dynamo.config.patch(error_on_recompile=True):
        again = play(compiled_env, steps)
        again_full = play(compiled_env, T_LIMIT + 2, start_t=T_LIMIT - 1)
    assert dict(counters["stats"]) == before
    compare(eager, again)
    compare(full, again_full)


def test_the_step_has_no_graph_break():
    """torch._dynamo.explain of one compiled-env step: the only break is the decision
    to reset (a data-dependent branch in maybe_reset), none in _step."""
    _, compiled_env = build("paper")
    tensordict = compiled_env.reset()
    tensordict.set(("agents", "action"), actions(1)[0])
    explanation = torch._dynamo.explain(compiled_env._step_and_maybe_reset)(tensordict)
    frames = {
        (frame.filename.rsplit("/", 1)[-1], frame.name)
        for reason in explanation.break_reasons
        for frame in reason.user_stack[-1:]
    }
    assert frames == {("uav_search.py", "maybe_reset")}, frames


def test_every_compile_path_passes_the_scalar_cpu_options(monkeypatch):
    """`compile=True`, `compile={...}` and `env.compile()` reach TorchRL's
    `EnvBase.compile` with `INDUCTOR_OPTIONS` under the caller's own options; a `mode`
    goes alone (torch.compile refuses mode and options together); `compile_env=true`
    on a TransformedEnv (TorchRL's own `compile`) gets them through `ENV_COMPILE`."""
    seen = []
    monkeypatch.setattr(EnvBase, "compile", lambda self, **kwargs: seen.append(kwargs) or self)
    UAVSearchEnv(num_envs=2, compile=True)
    UAVSearchEnv(num_envs=2, compile={"warmup": 3, "options": {"cpp.simdlen": None}})
    UAVSearchEnv(num_envs=2).compile(options={"max_fusion_size": 8})
    UAVSearchEnv(num_envs=2, compile={"mode": "max-autotune-no-cudagraphs"})
    base = UAVSearchEnv(num_envs=2)
    lawnmower = get_algorithm("lawnmower")(AlgoConfig(name="lawnmower"), base)
    assert isinstance(with_transforms(base, lawnmower, compile_env=True), TransformedEnv)
    assert seen == [
        {"warmup": None, "options": {"cpp.simdlen": 1}},
        {"warmup": 3, "options": {"cpp.simdlen": None}},
        {"warmup": None, "options": {"cpp.simdlen": 1, "max_fusion_size": 8}},
        {"warmup": None, "mode": "max-autotune-no-cudagraphs"},
        ENV_COMPILE,
    ]
    assert ENV_COMPILE["options"] == INDUCTOR_OPTIONS


def test_a_vectorised_compile_after_a_compiled_env_still_builds():
    """The env's scalar options stay its own: inductor caches the CPU's vector ISAs per
    process on first use, and disabling them there (`cpp.vec_isa_ok=False`) would leave
    every later vectorised kernel in the process without its headers (a C++ error)."""
    from torch._inductor import cpu_vec_isa

    torch._dynamo.reset()
    cpu_vec_isa.valid_vec_isa_list.cache_clear()  # the env's options are the first to ask
    values = torch.rand(4096, generator=torch.Generator().manual_seed(SEED))
    under_env_options = torch.compile(lambda x: (3 * x).cos().sum(), options=INDUCTOR_OPTIONS)
    assert torch.allclose(under_env_options(values), (3 * values).cos().sum(), rtol=1e-5)
    vectorised = torch.compile(lambda x: (2 * x + 1).sin().sum())
    assert torch.allclose(vectorised(values), (2 * values + 1).sin().sum(), rtol=1e-5)


def test_compiled_evaluation_through_transforms_equals_eager():
    """The evaluation path: a TransformedEnv (InitTracker, primer) compiled by
    `with_transforms`, played by a reference policy with memory (lawnmower)."""
    torch._dynamo.reset()
    algo_config = AlgoConfig(name="lawnmower")
    rollouts = []
    for compile_env in (False, True):
        base = UAVSearchEnv(num_envs=BATCH, n_uavs=N_UAVS, seed=SEED, spawn="random")
        algo = get_algorithm("lawnmower")(algo_config, base)
        env = with_transforms(base, algo, compile_env)
        assert isinstance(env, TransformedEnv)
        rollouts.append(greedy_rollout(algo.make_actor(), env, SEED, 2 * T_LIMIT))
    eager, compiled = rollouts
    assert bool(eager.get(("next", "done")).any())
    compare(list(eager.unbind(1)), list(compiled.unbind(1)))


def test_a_compiled_training_run_records_compile_env_in_its_identity(tmp_path):
    """CI's compiled paths end to end: a smoke run with compile_env=true and
    compile_update=true (the loss through torch.compile, tests/test_update_compile.py)
    trains, evaluates and records both keys, so its fingerprint is not the eager run's."""
    cfg = compose_config(
        "algo=dqn", "budget=smoke", "compile_env=true", "compile_update=true", "budget.num_envs=4"
    )
    summary = trainer.train(cfg, tmp_path)
    assert summary["status"] == "finished" and summary["updates"] > 0
    recorded = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert recorded["compile_env"] is True and recorded["compile_update"] is True
    eager = OmegaConf.to_container(
        compose_config("algo=dqn", "budget=smoke", "budget.num_envs=4", typed=False)
    )
    assert summary["fingerprint"] != fingerprint(eager)
    assert folder_variant(["compile_env=true"], "algo") == "@compile_env=true"
