"""How btuf starts other programs: never from the folder it is run in.

A ``pickle.py`` or ``socket.py`` lying in the current folder must not run as btuf's code.
The ``btuf`` console script keeps that folder off its module path (``python -m btuf_cli``
puts it first, like every ``python -m``), but the processes btuf starts need the same:

- worker processes (multiprocessing's spawn) start as ``python -c …``, which puts the
  current folder first on the module path unless ``PYTHONSAFEPATH`` is set (Python 3.11+);
- Ray adds the driver's current folder to its workers' module path;
- a program looked up on ``PATH`` is found in the current folder when ``PATH`` holds an
  empty or relative entry (``PATH=/usr/bin:``).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile

SAFE_PATH = "PYTHONSAFEPATH"


@contextlib.contextmanager
def safe_python_children():
    """Every Python process started inside (and what it starts) keeps the current folder
    off its module path: ``PYTHONSAFEPATH=1`` in the environment they inherit."""
    before = os.environ.get(SAFE_PATH)
    os.environ[SAFE_PATH] = "1"
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(SAFE_PATH, None)
        else:
            os.environ[SAFE_PATH] = before


@contextlib.contextmanager
def empty_folder():
    """A new, empty folder of this user's, removed at the end of the ``with``. A program
    that adds "the current folder" to other processes' module path (Ray's ``init``) is
    started in it (``contextlib.chdir``), so it adds a folder that holds nothing; the
    processes it leaves running may keep it as their current folder until then."""
    folder = tempfile.mkdtemp(prefix="btuf-")
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def which(program: str) -> str | None:
    """``shutil.which`` over the absolute entries of ``PATH`` only: an empty or relative
    entry would find ``program`` in the current folder."""
    path = os.environ.get("PATH", os.defpath)
    absolute = [entry for entry in path.split(os.pathsep) if os.path.isabs(entry)]
    return shutil.which(program, path=os.pathsep.join(absolute)) if absolute else None
