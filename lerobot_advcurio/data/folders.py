"""The folders the dataset writers make next to (or inside) a dataset, and how a finished one is swapped in.

Every folder a writer makes to stage episodes, build a dataset or park the previous one carries a
marker file (:data:`MARKER`) written the moment the folder is made. Cleanup only ever deletes a
folder that carries it, and only after deleting everything else in it, so a kill during cleanup
leaves a folder that is still recognisably ours. A folder at one of those paths without the marker
is someone else's: the writer refuses to start and names it, and nothing is deleted.

Two layouts:

* **siblings** (the usual one): ``<root>.partial``, ``<root>.building`` and ``<root>.old`` sit next
  to ``root``; the finished dataset is renamed into place (atomic on one filesystem).
* **inside** (``root`` is a mount point, e.g. a container volume, which cannot be renamed): the same
  folders are ``root/.advcurio-partial`` and so on, and the swap moves ``root``'s entries instead,
  with a journal that lets the next run finish an interrupted swap.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

MARKER = ".advcurio-owned"
INSIDE_PREFIX = ".advcurio-"  # the inside layout's folders; ignored when looking at root's own entries
_PHASE = "phase"  # the contents swap's journal, in the parked folder: "old" while parking, then "new"
_COMPLETE = "complete"  # in a build folder whose dataset is finished and may be swapped in
_DATASET = "dataset"  # the dataset inside a build or parked folder (sibling layout)


class FolderError(ValueError):
    """A folder in the way that the writers did not make; the message names it and the fix."""


@dataclass(frozen=True)
class Layout:
    """Where a writer stages, builds and parks for the dataset at ``root``."""

    root: Path
    staging: Path
    building: Path
    old: Path
    inside: bool

    @property
    def build_dataset(self) -> Path:
        """The dataset folder being built (LeRobot's ``root`` while building)."""
        return self.building / _DATASET


def layout(root: str | Path) -> Layout:
    """The layout for ``root`` (made absolute; ``.`` and ``a/b/..`` resolved to a named folder)."""
    root = Path(root).resolve()
    if os.path.ismount(root):
        return Layout(
            root,
            root / f"{INSIDE_PREFIX}partial",
            root / f"{INSIDE_PREFIX}building",
            root / f"{INSIDE_PREFIX}old",
            inside=True,
        )
    return Layout(
        root,
        root.with_name(root.name + ".partial"),
        root.with_name(root.name + ".building"),
        root.with_name(root.name + ".old"),
        inside=False,
    )


def own_entries(root: Path) -> list[Path]:
    """``root``'s entries that are not the inside layout's folders."""
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if not p.name.startswith(INSIDE_PREFIX))


def is_owned(path: Path) -> bool:
    return (path / MARKER).is_file()


def make_owned(path: Path, role: str) -> Path:
    """Make the folder ``path`` (it must not exist) and mark it ours."""
    path.mkdir(parents=True)
    (path / MARKER).write_text(json.dumps({"tool": "lerobot-advcurio", "role": role}) + "\n")
    return path


def foreign(path: Path, what: str) -> FolderError:
    return FolderError(
        f"{path} is in the way ({what}) but was not made by lerobot-advcurio (no {MARKER} file in it), so it "
        "is left alone: move or delete it yourself, or choose another --root"
    )


def check_owned(path: Path, what: str) -> None:
    """Raise :class:`FolderError` if ``path`` exists and is not ours."""
    if path.exists() and not (path.is_dir() and is_owned(path)):
        raise foreign(path, what)


def remove_owned(path: Path, what: str, last: tuple[str, ...] = ()) -> None:
    """Delete the folder ``path`` we made (nothing if it is gone): its entries first, the names in
    ``last`` next, the marker at the very end, so an interrupted delete leaves a marked folder."""
    if not path.exists():
        return
    check_owned(path, what)
    late = set(last) | {MARKER}
    for entry in sorted(path.iterdir()):
        if entry.name not in late:
            _delete(entry)
    for name in (*last, MARKER):
        if (path / name).exists() or (path / name).is_symlink():
            _delete(path / name)
    path.rmdir()


def _delete(entry: Path) -> None:
    if entry.is_dir() and not entry.is_symlink():
        shutil.rmtree(entry)
    else:
        entry.unlink()


def _move(entry: Path, target: Path) -> None:
    shutil.move(str(entry), str(target))  # a rename on one filesystem, else a copy


def recover(lay: Layout) -> None:
    """Finish or undo a swap that a previous run left half done (only folders we made are touched)."""
    parked = lay.root / f"{INSIDE_PREFIX}old"
    if parked.exists():  # a contents swap was under way: finish it when its build is complete
        check_owned(parked, "a dataset swap in progress")
        if (lay.building / _COMPLETE).is_file():
            _swap_contents(lay)
        else:  # cannot happen by construction (the journal starts after the build completes): undo
            for entry in own_entries(parked):
                if entry.name not in (MARKER, _PHASE) and not (lay.root / entry.name).exists():
                    os.replace(entry, lay.root / entry.name)
            remove_owned(parked, "a dataset swap in progress", last=(_PHASE,))
    if lay.old.exists():  # a rename swap died: bring the previous dataset back if root is gone
        check_owned(lay.old, "the previous dataset during a swap")
        previous = lay.old / _DATASET
        if previous.exists() and not lay.root.exists():
            os.replace(previous, lay.root)
        remove_owned(lay.old, "the previous dataset during a swap")


def start_build(lay: Layout) -> Path:
    """A fresh, marked build folder (a leftover one of ours is deleted first); returns the dataset path."""
    remove_owned(lay.building, "a dataset being built")
    make_owned(lay.building, "building")
    return lay.build_dataset


def discard_build(lay: Layout) -> None:
    remove_owned(lay.building, "a dataset being built")


def swap_into_place(lay: Layout) -> None:
    """Move the finished dataset at ``lay.build_dataset`` to ``lay.root``, replacing what was there.

    Sibling layout: ``root`` is renamed into ``<root>.old`` and the new dataset renamed into place,
    so a crash leaves one complete dataset (:func:`recover` restores the previous one if ``root``
    is missing). When ``root`` cannot be renamed (a mount point), its entries are swapped instead.
    """
    (lay.building / _COMPLETE).write_text("")
    if not lay.inside:
        parked = False
        try:
            if lay.root.exists():
                make_owned(lay.old, "old")
                os.replace(lay.root, lay.old / _DATASET)
                parked = True
            os.replace(lay.build_dataset, lay.root)
        except OSError as e:
            if e.errno not in (errno.EBUSY, errno.EXDEV) or parked:
                raise
            remove_owned(lay.old, "the previous dataset during a swap")  # root stays: swap its contents
        else:
            remove_owned(lay.old, "the previous dataset during a swap")
            discard_build(lay)
            return
    _swap_contents(lay)


def _swap_contents(lay: Layout) -> None:
    """Swap ``root``'s entries for the new dataset's, resumably: park the old entries in
    ``root/.advcurio-old`` (journal phase "old"), then move the new ones in (phase "new")."""
    parked = lay.root / f"{INSIDE_PREFIX}old"
    if not parked.exists():
        make_owned(parked, "old-contents")
        (parked / _PHASE).write_text("old")
    if (parked / _PHASE).read_text() == "old":
        for entry in own_entries(lay.root):
            os.replace(entry, parked / entry.name)
        (parked / _PHASE).write_text("new")
    new = lay.build_dataset
    if new.exists():
        for entry in sorted(new.iterdir()):
            target = lay.root / entry.name
            if target.exists():  # a partial copy from an interrupted move (phase "new": it is ours)
                _delete(target)
            _move(entry, target)
    remove_owned(parked, "a dataset swap in progress", last=(_PHASE,))
    discard_build(lay)
