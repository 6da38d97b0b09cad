"""With every realism field (SPEC §8) at its default the env is v2's bit for bit: the
committed trajectories (tests/data/v2_trajectories.pt, made at the v2 commit by
tests/data/make_v2_trajectories.py) are reproduced exactly, draws included."""

from __future__ import annotations

import pytest
import torch

from tests.data.make_v2_trajectories import OUT, PRESETS, trajectory

GOLDEN = torch.load(OUT, weights_only=True)


@pytest.mark.parametrize("preset", PRESETS)
def test_default_trajectories_are_v2_bit_for_bit(preset):
    recorded, now = GOLDEN[preset], trajectory(preset)
    assert set(now) == set(recorded)
    for key, value in recorded.items():
        assert torch.equal(now[key], value), f"{preset}: {key} differs from v2"
