"""Rehoming committed cells once a scenario adopts its own tuned values: they become the
`hparams=search` row, and nothing moves that the defaults still give or that no
composition gives."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from benchmarks import rehome

COMMITTED = rehome.ROOT / "results" / "grids" / "default" / "unknown"


def _grid_with(tmp_path: Path, *cells: str, search_valued: bool = False) -> Path:
    """A scratch grid holding the config.yaml of committed `unknown` cells (`algo/nN`).
    `search_valued`: each cell's runs trained with search's values, which are its
    `hparams=search` row once its learner adopted `unknown` values (moved unchanged)."""
    grids = tmp_path / "grids"
    for cell in cells:
        name, count = cell.split("/")
        moved = f"{rehome.comparison_folder(name)}/{count}"
        source = COMMITTED / (moved if search_valued and (COMMITTED / moved).is_dir() else cell)
        configs = sorted(source.glob("seed[01]/config.yaml"))
        assert configs, f"no committed runs in {source}"
        for config in configs:
            target = grids / "default" / "unknown" / cell / config.parent.name / config.name
            target.parent.mkdir(parents=True)
            shutil.copy(config, target)
    return grids


def _adopted_conf(tmp_path: Path, algo: str, **values) -> Path:
    """conf/ with `values` as `algo`'s adopted defaults on `unknown`, as `--adopt` writes."""
    conf = tmp_path / "conf"
    shutil.copytree(rehome.CONF_DIR, conf, ignore=shutil.ignore_patterns("__pycache__"))
    (conf / "hparams_by_scenario").mkdir(exist_ok=True)
    text = "# @package algo\n" + OmegaConf.to_yaml(OmegaConf.create(values))
    (conf / "hparams_by_scenario" / f"tuned_unknown_{algo}.yaml").write_text(text)
    return conf


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("dqn", ("dqn", [])),
        ("podqn@algo.front_end=linear", ("podqn", ["algo.front_end=linear"])),
        (
            "dqn@algo.hidden_sizes=[64,64],hparams=paper",
            ("dqn", ["algo.hidden_sizes=[64,64]", "hparams=paper"]),
        ),
    ],
)
def test_a_folder_name_reads_back_as_its_overrides(name, expected):
    assert rehome.split_folder(name) == expected


def test_committed_cells_are_what_their_folders_compose_today(tmp_path):
    """Without an adopted file nothing moves: composing each folder's overrides gives the
    recorded configs (a learner with adopted values and a variant with its own `hparams`
    choice, cells that no later adoption moves)."""
    grids = _grid_with(tmp_path, "dueling_dqn/n3", "podqn@hparams=front_end-linear/n4")
    assert rehome.rehome(grids, "unknown", "dueling_dqn") == []
    assert rehome.rehome(grids, "unknown", "podqn") == []


def test_adopted_values_move_the_old_cells_to_the_hparams_search_row(tmp_path):
    grids = _grid_with(tmp_path, "podqn/n3", "podqn@algo.front_end=linear/n3", search_valued=True)
    _grid_with(tmp_path, "dqn/n3")
    conf = _adopted_conf(tmp_path, "podqn", lr=0.004, updates_per_episode=16.0)
    moves = rehome.rehome(grids, "unknown", "podqn", dry_run=True, conf_dir=conf)
    assert [(a.parent.name, b.parent.name) for a, b in moves] == [
        ("podqn", "podqn@hparams=search"),
        ("podqn@algo.front_end=linear", "podqn@algo.front_end=linear,hparams=search"),
    ]
    assert all(source.is_dir() for source, _ in moves)  # a dry run moves nothing
    rehome.rehome(grids, "unknown", "podqn", conf_dir=conf)
    scenario = grids / "default" / "unknown"
    assert sorted(p.name for p in scenario.iterdir()) == [
        "dqn",  # another learner's defaults did not change
        "podqn@algo.front_end=linear,hparams=search",
        "podqn@hparams=search",
    ]
    assert (scenario / "podqn@hparams=search" / "n3" / "seed1" / "config.yaml").is_file()
    assert rehome.rehome(grids, "unknown", "podqn", conf_dir=conf) == []  # done once


def test_a_cell_no_composition_gives_is_refused_not_moved(tmp_path):
    grids = _grid_with(tmp_path, "dqn/n3")
    config = grids / "default" / "unknown" / "dqn" / "n3" / "seed0" / "config.yaml"
    config.write_text(config.read_text().replace("gamma: 0.95", "gamma: 0.5"))
    conf = _adopted_conf(tmp_path, "dqn", lr=0.004)
    with pytest.raises(rehome.RehomeRefused, match="neither today's defaults nor hparams=search"):
        rehome.rehome(grids, "unknown", "dqn", conf_dir=conf)
    assert config.is_file()
