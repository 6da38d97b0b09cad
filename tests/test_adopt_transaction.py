"""`confirm --adopt` is one transaction: every check (rehome's included) before the first
write, and a failure at any write leaves a tree whose cells are what their folders
compose, which a rerun completes. Rehome's own refusals are one line, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks import confirm, rehome, tune
from tests.test_rehome import _grid_with

VALUES = {"lr": 0.004, "updates_per_episode": 16.0}


def _verdict() -> dict:
    """A won confirmation of podqn on unknown, as `confirm` writes it."""
    rows = [
        {"label": "incumbent", "trial": None, "study_value": None, "values": {},
         "confirm_scores": {200: 11.0}, "confirm_mean": 11.0},
        {"label": "trial3", "trial": 3, "study_value": 12.5, "values": VALUES,
         "confirm_scores": {200: 12.0}, "confirm_mean": 12.0},
    ]  # fmt: skip
    return {
        "algo": "podqn", "study": "podqn", "scenario": "unknown", "winner": "trial3",
        "adopt": True, "adopted": False, "candidates": rows,
    }  # fmt: skip


def _tree(root: Path) -> dict[str, bytes | None]:
    """Every folder and file under `root` (files with their bytes)."""
    return {
        str(p.relative_to(root)): p.read_bytes() if p.is_file() else None
        for p in sorted(root.rglob("*"))
    }


def _setup(tmp_path: Path) -> tuple[Path, Path, Path]:
    grids = _grid_with(tmp_path, "podqn/n3", search_valued=True)
    return grids, tmp_path / "conf" / "hparams_by_scenario", tmp_path / "export"


def _adopt(root: Path) -> Path | None:
    """Adopt `_verdict()` into `root`'s tree (`_setup` makes one where there is none)."""
    if not (root / "grids").exists():
        _setup(root)
    defaults, export = root / "conf" / "hparams_by_scenario", root / "export"
    return confirm.apply_verdict(_verdict(), export, defaults, grids=root / "grids")


def test_a_refused_rehome_check_writes_nothing(tmp_path):
    """The target row exists: adoption wrote tuned_unknown_podqn.yaml, then rehome refused,
    and the old cells composed with the new values (the verdict said adopted: false)."""
    grids, _, _ = _setup(tmp_path)
    (grids / "default" / "unknown" / "podqn@hparams=search" / "n3").mkdir(parents=True)
    before = _tree(tmp_path)
    with pytest.raises(rehome.RehomeRefused, match="exists; not merging"):
        _adopt(tmp_path)
    assert _tree(tmp_path) == before


def test_a_failure_at_any_write_of_an_adoption_leaves_a_state_the_rerun_completes(
    tmp_path, monkeypatch
):
    """Each write step in turn (folder creation, cell move, folder removal, defaults file,
    verdict) raises: the defaults never change before every cell moved, the first write's
    failure leaves the tree as it was, and a rerun ends where an unbroken adoption ends."""
    clean = tmp_path / "clean"
    assert _adopt(clean) is not None
    done = _tree(clean)
    calls: list[str] = []
    injected = {"at": None}  # the write (1-based) that raises; None: count only

    def patch(owner, attribute):
        original = getattr(owner, attribute)

        def counted(*args, **kwargs):
            calls.append(attribute)
            if len(calls) == injected["at"]:
                raise OSError(f"injected failure of {attribute}")
            return original(*args, **kwargs)

        monkeypatch.setattr(owner, attribute, counted)

    def adopt_counted(root: Path) -> None:
        calls.clear()
        _adopt(root)

    for owner, attribute in [(Path, "mkdir"), (Path, "rename"), (Path, "rmdir"),
                             (tune, "atomic_write_text"), (confirm, "atomic_write_text")]:  # fmt: skip
        patch(owner, attribute)
    _setup(tmp_path / "count")
    adopt_counted(tmp_path / "count")
    writes = list(calls)
    assert {"rename", "atomic_write_text"} <= set(writes)
    for at in range(1, len(writes) + 1):
        root = tmp_path / f"fail{at}"
        injected["at"] = None
        _setup(root)
        before = _tree(root)
        injected["at"] = at
        with pytest.raises(OSError, match="injected"):
            adopt_counted(root)
        if at == 1:
            assert _tree(root) == before
        defaults = root / "conf" / "hparams_by_scenario" / "tuned_unknown_podqn.yaml"
        unmoved = root / "grids" / "default" / "unknown" / "podqn" / "n3"
        assert not (defaults.exists() and unmoved.exists()), f"after {writes[at - 1]} #{at}"
        injected["at"] = None
        adopt_counted(root)
        assert _tree(root) == done, f"the rerun after {writes[at - 1]} #{at}"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["nowhere", "dqn"], "unknown scenario 'nowhere'; known: "),
        (["unknown", "dqx"], "unknown learner 'dqx'; learners: "),
        (
            ["unknown", "dqn", "--grids", "/nonexistent/grids"],
            "--grids /nonexistent/grids: no such",
        ),
    ],
)
def test_rehome_refuses_an_unknown_scenario_or_a_missing_grids_folder(argv, message, capsys):
    """They exited 0 with "0 moved"."""
    assert rehome.main(argv) == 2
    error = capsys.readouterr().err
    assert message in error and len(error.splitlines()) == 1


def test_rehome_skips_another_learners_shortened_folder_and_refuses_its_own(tmp_path, capsys):
    """A hashed `~` folder raised ValueError from split_folder, whoever's it was. Another
    learner's is none of rehome's business; one of this learner cannot be read back into
    its overrides, so it is refused, naming it, before anything moves."""
    grids = _grid_with(tmp_path, "dqn/n3")
    hashed = grids / "default" / "unknown" / "vdn@algo.hidden_sizes=[64,64]~0123456789" / "n3"
    hashed.mkdir(parents=True)
    assert rehome.rehome(grids, "unknown", "dqn") == []
    own = grids / "default" / "unknown" / "dqn@algo.hidden_sizes=[64,64]~0123456789" / "n3"
    own.mkdir(parents=True)
    assert rehome.main(["unknown", "dqn", "--grids", str(grids)]) == 2
    error = capsys.readouterr().err
    assert "shortened (hashed) folder name" in error and str(own) in error
    assert len(error.splitlines()) == 1
