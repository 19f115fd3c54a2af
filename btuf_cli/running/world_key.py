"""This machine's key for world files: an HMAC-SHA256 mark says "btuf wrote this here".

A world file's plain sha256 checksum catches damage, but anyone can recompute it for a
crafted file. Restoring a simulator's saved state runs native code on its bytes (PyBullet
parses them), so btuf restores only the files it wrote itself straight away: those whose
``mark`` is the HMAC of their content under a secret kept in btuf's cache folder
(``world.key``, 32 random bytes, mode 0600, made on first use). Every other world file
(from another person or machine, or from before the key existed) is first restored in a
child process (``world_check``). Without a usable key btuf marks nothing, and so checks
every file: slower, never less safe.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat

from btuf_cli.document import cache

NAME = "world.key"
SIZE = 32


def _path():
    return cache.folder() / NAME


def _read(path) -> bytes | None:
    """The key, if the file is a regular file of ours that only we can read or write."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_uid != os.getuid() or info.st_mode & 0o077:
            return None
        data = os.read(fd, SIZE + 1)
    finally:
        os.close(fd)
    return data if len(data) == SIZE else None


def _create(path) -> bytes | None:
    """Make the key: written whole to a private temporary file, then linked into place,
    so that a racing btuf either wins or reads the winner's complete key."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{NAME}.{os.getpid()}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
        try:
            os.write(fd, os.urandom(SIZE))
            os.fsync(fd)
        finally:
            os.close(fd)
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass
        finally:
            os.unlink(tmp)
    except OSError:
        return None
    return _read(path)


def key(create: bool = False) -> bytes | None:
    """This machine's key (made when ``create`` and there is none), or None."""
    path = _path()
    found = _read(path)
    if found is None and create and not os.path.lexists(path):
        found = _create(path)
    return found


def mark(body: bytes) -> str | None:
    """The mark for a world file's canonical content (None without a key)."""
    secret = key(create=True)
    return None if secret is None else hmac.new(secret, body, hashlib.sha256).hexdigest()


def verify(body: bytes, given: str) -> bool:
    secret = key()
    return secret is not None and hmac.compare_digest(hmac.new(secret, body, hashlib.sha256).hexdigest(), given)
