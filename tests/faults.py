"""Fault injection for btuf's file writes: run one command in a forked child whose
write-related system calls (open for writing, write, fsync, fchmod, rename, truncate,
unlink) inside one folder are counted, and fail (EIO, ENOSPC) or SIGKILL the child at
the N-th of them. A fork is a real process dying at a real point: the kernel drops its
lock, its half-written files stay behind, exactly as after kill -9 or a power cut."""

from __future__ import annotations

import errno
import os
import signal
from dataclasses import dataclass
from pathlib import Path

WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND
FD_CALLS = ("write", "fsync", "fchmod", "ftruncate")
PATH_CALLS = ("replace", "rename", "unlink")


@dataclass
class Outcome:
    code: int | None  # exit status, None when killed
    killed: bool
    stdout: str
    stderr: str
    calls: int  # write-related calls the command made in the folder (up to the fault)


def run(argv: list[str], folder: Path, fault: int | None = None, mode: str = "count") -> Outcome:
    """Run ``btuf ARGV`` in a child; ``mode``: count, kill, eio or enospc at call ``fault``."""
    folder = Path(os.path.realpath(folder))
    out_path, err_path, count_path = folder.parent / "out.txt", folder.parent / "err.txt", folder.parent / "count.txt"
    pid = os.fork()
    if pid == 0:  # the child: never returns
        try:
            _child(argv, folder, fault, mode, out_path, err_path, count_path)
        finally:
            os._exit(99)
    _, status = os.waitpid(pid, 0)
    killed = os.WIFSIGNALED(status)
    code = None if killed else os.WEXITSTATUS(status)
    calls = int(count_path.read_text() or 0) if count_path.exists() else 0
    result = Outcome(code, killed, out_path.read_text(errors="replace"), err_path.read_text(errors="replace"), calls)
    for path in (out_path, err_path, count_path):
        path.unlink(missing_ok=True)
    return result


def _child(argv, folder: Path, fault, mode, out_path, err_path, count_path) -> None:
    import sys

    out = os.open(out_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    err = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    counter = os.open(count_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(out, 1)
    os.dup2(err, 2)
    sys.stdout = open(1, "w", encoding="utf-8", closefd=False)  # not pytest's capture objects
    sys.stderr = open(2, "w", encoding="utf-8", closefd=False)
    calls = [0]
    real = {name: getattr(os, name) for name in ("open",) + FD_CALLS + PATH_CALLS}

    def inside(path) -> bool:
        try:
            return Path(os.path.realpath(path)).parent == folder or Path(os.path.realpath(path)) == folder
        except (OSError, TypeError, ValueError):
            return False

    def hit() -> None:
        calls[0] += 1
        os.lseek(counter, 0, 0)
        real["ftruncate"](counter, 0)
        real["write"](counter, str(calls[0]).encode())
        if calls[0] == fault:
            if mode == "kill":
                os.kill(os.getpid(), signal.SIGKILL)
            raise OSError(errno.EIO if mode == "eio" else errno.ENOSPC, os.strerror(errno.EIO if mode == "eio" else errno.ENOSPC))

    def wrap_fd(name):
        def call(fd, *args, **kwargs):
            try:
                where = os.readlink(f"/proc/self/fd/{fd}")
            except OSError:
                where = ""
            if where and inside(where):
                hit()
            return real[name](fd, *args, **kwargs)

        return call

    def wrap_path(name):
        def call(path, *args, **kwargs):
            if inside(path):
                hit()
            return real[name](path, *args, **kwargs)

        return call

    def wrapped_open(path, flags, *args, **kwargs):
        if flags & WRITE_FLAGS and inside(path):
            hit()
        return real["open"](path, flags, *args, **kwargs)

    from btuf_cli import cli

    for name in FD_CALLS:
        setattr(os, name, wrap_fd(name))
    for name in PATH_CALLS:
        setattr(os, name, wrap_path(name))
    os.open = wrapped_open
    code = 3
    try:
        code = cli.run(argv)
    except BaseException:  # noqa: BLE001 - a traceback here is what the test looks for
        import traceback

        traceback.print_exc()
        code = 98
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except OSError:
            pass
    os._exit(code)
