"""A new folder written whole: every file goes into a hidden folder beside the target, which
is then renamed into place (over an empty folder, which rename(2) allows), so a refused or
interrupted write leaves nothing. Used by ``unpack`` and ``init-plugin``."""

from __future__ import annotations

import os
from pathlib import Path

from btuf_cli.document import store
from btuf_cli.errors import BtufError


def check(folder: Path) -> None:
    """Refuse a target that is not a new or an empty folder (before anything is written)."""
    if os.path.islink(folder):
        raise BtufError(f"{folder}: is a symbolic link; write into a new folder")
    if folder.exists():
        if not folder.is_dir():
            raise BtufError(f"{folder}: exists and is not a folder; write into a new folder")
        if any(folder.iterdir()):
            raise BtufError(f"{folder}: is not empty; write into a new or an empty folder")
    if not folder.parent.is_dir():
        raise BtufError(f"{folder.parent}: no such folder")


def write(folder: Path, members: dict) -> None:
    """Write every member into a new hidden folder beside ``folder``, then rename it into
    place (over an empty ``folder``): all of it or nothing. ``members``: relative path → bytes."""
    import shutil
    import tempfile

    umask = os.umask(0)
    os.umask(umask)
    try:
        fresh = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".new", dir=folder.parent))
    except OSError as exc:
        raise store.os_error(folder.parent, exc, "write here") from None
    try:
        for name, data in sorted(members.items()):
            target = fresh / name
            target.parent.mkdir(0o777 & ~umask, parents=True, exist_ok=True)
            fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC,
                         0o666 & ~umask)
            try:
                store.write_all(fd, data)
                os.fsync(fd)
            finally:
                os.close(fd)
        os.chmod(fresh, 0o777 & ~umask)
        os.rename(fresh, folder)
    except BaseException as exc:
        shutil.rmtree(fresh, ignore_errors=True)
        if isinstance(exc, OSError):
            raise store.os_error(folder, exc, "write it") from None
        raise
    _sync(folder.parent)


def _sync(folder: Path) -> None:
    """Make the rename itself survive a power cut."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
