"""Rehome committed cells after a scenario adopts its own tuned values (SPEC §9).

`python -m benchmarks.tune <algo> --scenario <s> --adopt` makes
`conf/hparams_by_scenario/tuned_<s>_<algo>.yaml` the learner's defaults on that scenario.
Its committed cells, trained with `search`'s values, are then no longer what their
folder's command gives, and `make results-<s>` would refuse them ("holds a run of another
config"). They are exactly what `hparams=search` gives, the row that compares tuning once
with tuning per scenario, so they move to that override's folder: `<algo>@hparams=search`,
or `<algo>@algo.x=y,hparams=search` for a variant. Nothing moves unless composing the new
folder's overrides gives every run's recorded config; a cell whose config the defaults
still give stays.

    python -m benchmarks.rehome unknown dueling_dqn [--grids results/grids] [--dry-run]

Every check comes before the first move (`RehomeRefused`, exit 2: an unknown scenario or
learner, a missing grids folder, a cell no composition gives, a target that exists, a
shortened folder name of this learner that cannot be read back), and `benchmarks.confirm
--adopt` plans the moves against its new defaults before it writes any file.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from algos.registry import ALGORITHMS, LEARNERS
from conf.run_identity import config_differences, folder_variant, run_record
from conf.schema import register_configs

ROOT = Path(__file__).resolve().parents[1]
CONF_DIR = ROOT / "conf"
COMPARISON = "hparams=search"
"""The override that keeps search's values on every scenario (conf/hparams/search.yaml)."""


class RehomeRefused(ValueError):
    """A check failed before any cell moved; the message names the cell or argument."""


def scenarios(conf_dir: Path = CONF_DIR) -> list[str]:
    return sorted(path.stem for path in (conf_dir / "env").glob("*.yaml"))


def split_folder(name: str) -> tuple[str, list[str]]:
    """`podqn@algo.front_end=linear,hparams=paper` -> ("podqn", [the two overrides])."""
    base, _, variant = name.partition("@")
    if "~" in variant:
        raise RehomeRefused(f"{name}: a shortened (hashed) folder name cannot be read back")
    overrides: list[str] = []
    for part in variant.split(",") if variant else []:
        if "=" in part or not overrides:
            overrides.append(part)
        else:  # a comma inside a value, e.g. a list
            overrides[-1] += f",{part}"
    return base, overrides


def comparison_folder(name: str) -> str:
    """The folder an `algo` level's cells move to: `podqn` -> `podqn@hparams=search`,
    `podqn@algo.front_end=linear` -> `podqn@algo.front_end=linear,hparams=search`."""
    base, variant = split_folder(name)
    return f"{base}{folder_variant([*variant, COMPARISON], 'algo')}"


def cell_overrides(grids: Path, cell: Path) -> list[str]:
    """The overrides that name a cell's folder `<budget>/<scenario>/<algo>/n<N>` (each
    level with its variant suffix), as `make reproduce` passes them."""
    budget, scenario, algo, count = cell.relative_to(grids).parts
    overrides = []
    for group, level in (("budget", budget), ("env", scenario), ("algo", algo)):
        base, variant = split_folder(level)
        overrides += [f"{group}={base}", *variant]
    return [*overrides, f"env.n_uavs={count.removeprefix('n')}"]


def composed_record(overrides: Sequence[str]) -> dict:
    """The config a run of these overrides records in its config.yaml."""
    return run_record(OmegaConf.to_object(compose("config", overrides=list(overrides))))


def _differs(cell: Path, overrides: Sequence[str]) -> bool:
    """Whether any seed's recorded config differs from what `overrides` compose."""
    for config in sorted(cell.glob("seed*/config.yaml")):
        recorded = OmegaConf.to_container(OmegaConf.load(config))
        seed = config.parent.name.removeprefix("seed")
        if config_differences(recorded, composed_record([*overrides, f"seed={seed}"])):
            return True
    return False


def rehome(
    grids: Path, scenario: str, algo: str, dry_run: bool = False, conf_dir: Path = CONF_DIR
) -> list[tuple[Path, Path]]:
    """Move `algo`'s cells on `scenario` (every budget and variant) whose config today's
    defaults (`conf_dir`) no longer give to their `hparams=search` folder; returns the
    (from, to) pairs. Every check passes before the first move (`RehomeRefused`)."""
    if scenario not in (known := scenarios(conf_dir)):
        raise RehomeRefused(f"unknown scenario {scenario!r}; known: {', '.join(known)}")
    if algo not in LEARNERS:
        raise RehomeRefused(f"unknown learner {algo!r}; learners: {', '.join(LEARNERS)}")
    if not grids.is_dir():
        raise RehomeRefused(f"--grids {grids}: no such folder")
    register_configs(ALGORITHMS)
    moves = []
    with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3"):
        for cell in sorted(grids.glob("*/*/*/n*")):
            _, level, name, _ = cell.relative_to(grids).parts
            # Another learner's or scenario's folder is not read: its name may be shortened.
            if level.partition("@")[0] != scenario or name.partition("@")[0] != algo:
                continue
            try:
                variant, overrides = split_folder(name)[1], cell_overrides(grids, cell)
            except RehomeRefused as error:
                raise RehomeRefused(f"{cell}: {error}; check and move it by hand") from None
            if COMPARISON in variant:
                continue
            if not _differs(cell, overrides):
                continue  # still what its folder's command gives
            if _differs(cell, [*overrides, COMPARISON]):
                raise RehomeRefused(
                    f"{cell}: its runs are neither today's defaults nor "
                    f"{COMPARISON}'s; retrain it or move it by hand"
                )
            target = cell.parents[1] / comparison_folder(name) / cell.name
            if target.exists():
                raise RehomeRefused(f"{target} exists; not merging {cell} into it")
            moves.append((cell, target))
    if dry_run:
        for source, target in moves:
            print(f"[rehome] {source} -> {target} (dry run)")
    else:
        apply_moves(moves, grids, scenario, algo)
    return moves


def apply_moves(moves: list[tuple[Path, Path]], grids: Path, scenario: str, algo: str) -> None:
    """Move each planned cell (one rename each: a killed rehome leaves whole cells, and a
    rerun plans the rest), then remove the learner's folders on the scenario left empty
    (by these moves, or by a rehome killed between a move and the removal)."""
    for source, target in moves:
        print(f"[rehome] {source} -> {target}")
        target.parent.mkdir(parents=True, exist_ok=True)
        source.rename(target)
    for folder in sorted(grids.glob("*/*/*")):
        level, name = folder.parent.name, folder.name
        mine = level.partition("@")[0] == scenario and name.partition("@")[0] == algo
        if mine and folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.rehome", description=__doc__)
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("scenario", help="the env preset whose defaults changed")
    parser.add_argument("algo", help="the learner whose defaults changed")
    parser.add_argument("--grids", type=Path, default=ROOT / "results" / "grids")
    parser.add_argument("--dry-run", action="store_true", help="list the moves only")
    args = parser.parse_args(argv)
    try:
        moves = rehome(args.grids, args.scenario, args.algo, args.dry_run)
    except RehomeRefused as error:
        print(f"error: [rehome] {error}", file=sys.stderr)
        return 2
    print(f"[rehome] {len(moves)} cell(s) {'to move' if args.dry_run else 'moved'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
