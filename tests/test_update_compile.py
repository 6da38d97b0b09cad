"""`compile_update=true`: the feed-forward learners' loss through torch.compile (issue 26,
"where else it pays"), and `benchmarks.perf.compile_gains`, which measures it."""

from __future__ import annotations

import pytest

from benchmarks.perf import compile_gains
from benchmarks.perf.train_throughput import compose_config
from conf.checks import ConfigValueError

pytestmark = pytest.mark.xdist_group("compile")  # compiles: keep them on one worker


def test_the_compiled_update_is_one_graph_and_gives_the_eager_losses():
    """DQN, 2 seeds stacked as a grid trains them: dynamo captures the vmapped loss and its
    backward in one graph without a break, and each update's losses (the same batches, from
    the same weights) equal the eager stack's within float error."""
    row = compile_gains.measure_update("dqn", n_uavs=3, threads=1, updates=3, seeds=2)
    assert row["error"] == ""
    assert (row["graphs"], row["graph_breaks"]) == (1, 0)
    assert row["max_loss_diff"] < 1e-4
    assert row["compiled_ms"] > 0 and row["calls_per_run"] > 0


@pytest.mark.parametrize(
    ("algo", "why"), [("podqn", "is recurrent"), ("qmix", "is recurrent"), ("random", "no update")]
)
def test_compile_update_is_refused_where_it_would_compile_nothing(algo, why):
    cfg = compose_config(f"algo={algo}", "compile_update=true")
    with pytest.raises(ConfigValueError, match=f"compile_update=true.*algo={algo} .*{why}"):
        cfg.validate()


def test_compile_update_is_accepted_for_a_feed_forward_learner():
    compose_config("algo=double_dqn", "compile_update=true").validate()
