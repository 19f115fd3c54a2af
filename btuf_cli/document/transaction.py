"""btuf's one write protocol: a tree file and its history move together.

Every command that changes a tree (edits, undo, redo, ``new``) goes through ``changing``:

1. **lock** ``.TREE.lock`` (flock, never through a symbolic link; the kernel drops it
   when a process dies, so a killed command leaves no stale lock);
2. **recover**: the history's torn last line, or a last change that never reached the
   file, is cut off (``history.recover``), and stale temporary files are removed;
3. **prepare** the new text in a temporary file beside the tree, synced to disk;
4. **journal**: append the history entry (with the fingerprints of the file before and
   after), synced;
5. **deliver**: print the new ids on stdout and flush them — a script that cannot read
   them would redo the edit, so an edit whose ids cannot be written does not happen;
6. **install**: rename the temporary file over the tree, sync the folder.

An error or Ctrl-C at 3–6 undoes what was done (the temporary file removed, the entry
cut off) and leaves the tree and its history byte-identical, as does bad input found
before. A crash (kill -9, power loss) at 4–6 leaves the old tree and an entry that
names it as ``prior``, which step 2 of the next command that locks the tree — or
``history.entries`` for a reader — recognises and drops. So
after any failure, either the change happened and is recorded, or neither.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Callable, Optional

from btuf_cli.document import history, store
from btuf_cli.document.cache import fingerprint
from btuf_cli.errors import BtufError


class Change:
    """One locked change of a tree: read it, then ``commit`` the new text once."""

    def __init__(self, shown: Path, path: Path, entries: list[dict]):
        self.shown = shown  # the path as the user gave it (messages)
        self.path = path  # the file actually written: a symbolic link's target
        self.entries = entries  # the history as it stands, read once when it was settled

    def exists(self) -> bool:
        return self.path.exists() or self.path.is_symlink()

    def read(self) -> str:
        return store.read_text(self.path) if self.shown == self.path else _read_as(self.path, self.shown)

    def commit(self, text: str, entry: dict, current: Optional[str], deliver: Optional[Callable[[], None]] = None) -> None:
        """Write ``text`` as the tree and ``entry`` into its history (steps 3–6)."""
        _refuse_read_only(self.path, self.shown)
        entry = {**entry, "prior": None if current is None else fingerprint(current), "after": fingerprint(text)}
        tmp = store.prepare(self.path, text)
        mark = None
        try:
            mark = history.append(self.path, entry)
            if deliver is not None:
                deliver()
            store.install(tmp, self.path)
        except BaseException:
            store.discard(tmp)
            if mark is not None:
                history.take_back(self.path, mark)
            raise
        if entry["op"] == "new":
            history.compact(self.path)


@contextlib.contextmanager
def changing(path: Path):
    """Lock ``path``'s tree and settle what an interrupted writer left (steps 1–2), so
    that a hand edit made later cannot hide it; ``commit`` does the rest."""
    real = store.target(path)
    with store.locked(real):
        yield Change(path, real, history.recover(real))


def append_locked(path: Path, entry: dict) -> None:
    """Record something that does not change the tree (a run) under the tree's lock."""
    real = store.target(path)
    with store.locked(real):
        history.recover(real)
        history.append(real, entry)


def record_run(path: Path, entry: dict, world: Path, text: str) -> None:
    """Record a run of ``--world`` and install the world file it left, as one change (the
    caller holds the world's lock). The new world is written beside its file; then, under
    the tree's lock, renamed to the tree's pending world (``.WORLD.CRC.pending``, named
    after the tree), the entry (naming that file) appended to the tree's history, and the
    pending file renamed over the world. A crash before that last rename leaves an entry
    whose pending file still exists, which readers and the next writer drop (removing the
    file): the history counts a run exactly when the world file does, whatever happens to
    the world file later."""
    real = store.target(path)
    world = Path(os.path.abspath(world))
    pending = history.pending_world(world, real)
    entry = {**entry, "world": {"file": str(world), "pending": pending}}
    tmp = store.prepare(world, text)
    try:
        with store.locked(real):
            history.recover(real)  # drops an entry of a run that died, and its pending world
            try:
                os.replace(tmp, pending)  # also over one left by a run that died before its entry
            except OSError as exc:
                raise store.os_error(world, exc, "write the world file") from None
            mark = None
            try:
                mark = history.append(real, entry)
                store.install(pending, world)
            except BaseException:
                if mark is not None:
                    history.take_back(real, mark)  # should this fail, the pending file keeps the entry dropped
                store.discard(pending)
                raise
    except BaseException:
        store.discard(tmp)
        raise


def settle(path: Path) -> None:
    """What the next writer does first: settle what a crashed one left (for tests and tools)."""
    real = store.target(path)
    with store.locked(real):
        history.recover(real)


def _read_as(path: Path, shown: Path) -> str:
    try:
        return store.read_text(path)
    except BtufError as exc:
        raise BtufError(f"{shown} (a link to {path}): {str(exc).split(': ', 1)[-1]}") from None


def _refuse_read_only(path: Path, shown: Path) -> None:
    store.refuse_read_only(path, shown, "edit it")
