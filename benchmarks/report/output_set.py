"""The report's output set is replaced as one: a killed report leaves the old set or the new.

Each file was always written atomically, but a report killed while drawing its figures
left a new summary.md beside the old marl_eval.json and plots: a folder that looks
complete and is of two reports. So the whole set is written into a staging sibling
(`.<out>.report-new`) and swapped in only once it is complete:

- the output folder holds files only (a report folder such as results/<scenario>/):
  files the report does not write (the `--absolute` cache, anything another tool put
  there) are hard-linked into the staging folder, the old folder is renamed aside
  (`.<out>.report-old`), the staging folder renamed in, the old one deleted. Every
  moment, `out` is a whole set or absent with the old set aside.
- it holds folders (the sweep folder itself, the default `--out`, whose run folders
  cannot move while a trainer may be writing them): the staged files are renamed in one
  by one. A kill mid-render still leaves the old set; only a kill inside that loop of
  renames (no rendering in it) can leave a mix.

A report owns the names `OWNED` (build.OUTPUT_FILES, `<scenario>` any label): an owned
file that the new set lacks (a figure of a scenario no longer reported) goes with the
old set. A report that starts after a killed one first restores or deletes what that
one left (`recover`).
"""

from __future__ import annotations

import fnmatch
import os
import shutil
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path


def staging_of(out_dir: Path) -> Path:
    return out_dir.parent / f".{out_dir.name}.report-new"


def aside_of(out_dir: Path) -> Path:
    return out_dir.parent / f".{out_dir.name}.report-old"


def owns(name: str, patterns: Iterable[str]) -> bool:
    return any(fnmatch.fnmatchcase(name, p.replace("<scenario>", "*")) for p in patterns)


def recover(out_dir: Path) -> None:
    """Undo what a report killed mid-swap left: the old set back where the new one never
    arrived, and any leftover staging or old folder deleted."""
    aside, staging = aside_of(out_dir), staging_of(out_dir)
    if aside.exists():
        if out_dir.exists():  # the new set was in: the old one only waited to be deleted
            shutil.rmtree(aside)
        else:  # killed between the two renames
            aside.rename(out_dir)
    if staging.exists():
        shutil.rmtree(staging)


@contextmanager
def staged(out_dir: Path, patterns: Iterable[str]) -> Iterator[Path]:
    """A folder to write the whole output set into; it replaces `out_dir`'s set when the
    block ends without an error, and is deleted when it raises."""
    patterns = tuple(patterns)
    recover(out_dir)
    staging = staging_of(out_dir)
    staging.mkdir(parents=True)
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    _swap_in(staging, out_dir, patterns)


def _swap_in(staging: Path, out_dir: Path, patterns: tuple[str, ...]) -> None:
    if not out_dir.exists():
        staging.rename(out_dir)
        return
    entries = list(out_dir.iterdir())
    if any(entry.is_dir() and not entry.is_symlink() for entry in entries):
        _replace_files(staging, out_dir, entries, patterns)
        return
    for entry in entries:
        if not owns(entry.name, patterns) and not (staging / entry.name).exists():
            _carry(entry, staging / entry.name)
    shutil.copymode(out_dir, staging)
    aside = aside_of(out_dir)
    out_dir.rename(aside)
    staging.rename(out_dir)
    shutil.rmtree(aside)


def _carry(source: Path, target: Path) -> None:
    """The same file in the new set, without copying its bytes where the disk allows."""
    if source.is_symlink():
        target.symlink_to(os.readlink(source))
        return
    try:
        os.link(source, target)
    except OSError:  # a filesystem without hard links
        shutil.copy2(source, target)


def _replace_files(
    staging: Path, out_dir: Path, entries: list[Path], patterns: tuple[str, ...]
) -> None:
    written = {path.name for path in staging.iterdir()}
    for name in sorted(written):
        os.replace(staging / name, out_dir / name)
    for entry in entries:
        if entry.is_file() and owns(entry.name, patterns) and entry.name not in written:
            entry.unlink()
    staging.rmdir()
