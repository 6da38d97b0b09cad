"""Budget presets: `long` is the default run four times over, on the same schedule."""

from __future__ import annotations

from tests.conftest import compose_config


def test_long_is_four_default_runs_with_the_same_schedule():
    default = compose_config("budget=default").budget
    long = compose_config("budget=long").budget
    long.validate()
    assert long.name == "long"
    assert long.total_frames == 4 * default.total_frames == 320_000
    assert long.eval_every == 8_000
    # epsilon reaches its floor at the same fraction of the run
    assert long.eps_anneal_frames / long.total_frames == (
        default.eps_anneal_frames / default.total_frames
    )
    # checkpoints at every 5th evaluation, as in the default
    assert long.checkpoint_every / long.eval_every == default.checkpoint_every / default.eval_every
    batch_frames = long.num_envs * compose_config("budget=long").env.t_limit
    assert long.total_frames % batch_frames == 0 and long.eval_every % batch_frames == 0
    for per_batch in ("num_envs", "eval_episodes", "learning_starts"):
        assert getattr(long, per_batch) == getattr(default, per_batch), per_batch
