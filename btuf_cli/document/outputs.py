"""Outputs never replace inputs: the one check that every command which writes a file
makes before it writes anything (or creates a lock beside it).

An output path is refused, exit 2, when it is

- one of the command's inputs: the same file by name, through a symbolic link, or a
  hard link of it (the same device and inode);
- a device (``/dev/null``), a FIFO or a socket: a write renames a new file over the
  output, which would replace the device itself;
- btuf's history or lock of some file (``.NAME.history``, ``.NAME.lock``), by its name,
  whether it exists or not;
- an existing file of one of btuf's own kinds (a tree, a history, a world file, a sweep's
  results, a learned skill, a demonstration, a trace, a Groot2 log) other than the kind
  the command writes there. The kind is told by the file's content, from a bounded
  prefix of a regular file only: a FIFO or a device is never opened.

A command may write over its own kind of output: a trace over an earlier trace, a
world over the world it continues, a picture over a picture (pictures, videos and XML
exports are no kind of btuf's, so they never protect themselves from btuf). Only the
standard library is imported: the edit commands check their ``--render`` picture too.
"""

from __future__ import annotations

import json
import os
import re
import stat
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence, Union

from btuf_cli.errors import BtufError

Where = Union[Path, str]

TREE = "tree"
HISTORY = "history"
LOCK = "lock"
WORLD = "world"
RESULTS = "results"
SKILL = "skill"
DEMO = "demo"
TRACE = "trace"
BTLOG = "btlog"

#: How an error names each kind.
KIND_NAMES = {
    TREE: "a btuf tree",
    HISTORY: "btuf's history of a tree",
    LOCK: "btuf's lock of a file",
    WORLD: "a btuf world file",
    RESULTS: "a btuf sweep results file",
    SKILL: "a learned-skill file",
    DEMO: "a btuf demonstration",
    TRACE: "a trace of `btuf run`",
    BTLOG: "a Groot2 log",
}

#: How much of a file is read to tell its kind: every marker sits in its first line or lines.
PREFIX = 64 * 1024

_TREE_HEADER = b"# A btuf behaviour tree."
_TREE_FORMAT = re.compile(rb"(?m)^format\s*=\s*\d+\s*$")
_TREE_STRUCTURE = re.compile(rb"(?m)^structure\s*=")
_HISTORY = re.compile(rb'\A\{\s*"time"\s*:\s*"[^"]*"\s*,\s*"op"\s*:')
_WORLD = re.compile(rb'\A\{\s*"blackboard"\s*:|"btuf_world"\s*:')
_RESULTS = re.compile(rb'\A\{\s*"btuf_sweep"\s*:')
_SKILL = re.compile(rb'(?m)^format\s*=\s*"btuf-learned-skill"')
_SKILL_NAME = re.compile(rb'(?m)^name\s*=\s*"([^"\\]*)"')
_DEMO = re.compile(rb'"format"\s*:\s*"btuf-demo"')
_BTLOG = b"BTCPP4-FileLogger2"
_TRACE_KEYS = ("tick", "node", "new")


def sidecar_name(path: Where) -> Optional[str]:
    """HISTORY or LOCK for a name that btuf gives a history or a lock (``.NAME.history``)."""
    name = Path(path).name
    if name.startswith(".") and len(name) > 1:
        for kind, suffix in ((HISTORY, ".history"), (LOCK, ".lock")):
            if name.endswith(suffix) and len(name) > len(suffix) + 1:
                return kind
    return None


def _prefix(path: Where) -> Optional[bytes]:
    """The first PREFIX bytes of a regular file; None for anything else (missing, a
    folder, a FIFO, a device) or a file that cannot be read."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return None
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):  # swapped for something else meanwhile
            return None
        return os.read(fd, PREFIX)
    except OSError:
        return None
    finally:
        os.close(fd)


def _first_line(head: bytes) -> Optional[dict]:
    line = head.split(b"\n", 1)[0]
    try:
        item = json.loads(line)
    except (ValueError, UnicodeDecodeError, RecursionError):
        return None
    return item if isinstance(item, dict) else None


def kind_of(path: Where) -> Optional[str]:
    """Which of btuf's kinds of file ``path`` is (``TREE``, ``WORLD``, …), or None: by
    its name for a history or lock, else by a bounded prefix of its content."""
    named = sidecar_name(path)
    if named is not None:
        return named
    head = _prefix(path)
    if not head:
        return None
    if head.startswith(_TREE_HEADER) or (_TREE_FORMAT.search(head) and _TREE_STRUCTURE.search(head)):
        return TREE
    if head.startswith(_BTLOG):
        return BTLOG
    if _SKILL.search(head):
        return SKILL
    if _RESULTS.match(head):
        return RESULTS
    if _HISTORY.match(head):
        return HISTORY
    if _WORLD.search(head) and head.lstrip().startswith(b"{"):
        return WORLD
    first = head.split(b"\n", 1)[0]
    if _DEMO.search(first):
        return DEMO
    item = _first_line(head)
    if item is not None and all(key in item for key in _TRACE_KEYS):
        return TRACE
    return None


def skill_name(path: Where) -> Optional[str]:
    """The skill a learned-skill file teaches (its top-level ``name``), from its prefix."""
    head = _prefix(path) or b""
    found = _SKILL_NAME.search(head.split(b"\n[", 1)[0])
    return found.group(1).decode("utf-8", "replace") if found else None


def same_file(a: Where, b: Where) -> bool:
    """Whether two paths name one file: the same real path (symbolic links resolved), or
    the same device and inode (a hard link)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        first, second = os.stat(a), os.stat(b)
    except OSError:
        return False
    return (first.st_dev, first.st_ino) == (second.st_dev, second.st_ino)


def scene_file(scene: Optional[str]) -> list[tuple[Where, str]]:
    """The input a ``--scene`` option names when it is a file rather than a registered scene."""
    return [(scene, "the scene file")] if scene is not None and os.path.isfile(scene) else []


def refuse(output: Where, what: str, inputs: Iterable[tuple[Where, str]] = (), own: Optional[str] = None,
           owns: Optional[Callable[[Path], bool]] = None, only_own: bool = False) -> None:
    """Refuse (exit 2) to write ``what`` (``"the trace"``) to ``output`` when that would
    replace one of ``inputs`` (pairs of a path and its description, ``"the tree"``) or a
    file of btuf's that is not this command's own kind of output ``own``. ``owns`` may
    narrow which files of that kind are the command's own (a skill file of the same
    name); ``only_own`` refuses every other existing file too, not only btuf's (a sweep
    appends to its results file, so anything else there would be kept half-overwritten)."""
    if str(output) == "-":
        return
    out = Path(output)
    for given, description in inputs:
        if given is not None and str(given) != "-" and same_file(out, given):
            also = f" {given}" if str(given) != str(output) else ""
            raise BtufError(f"{output}: is {description}{also} itself; write {what} elsewhere")
    if _not_plain(out):
        raise BtufError(f"{output}: is not a plain file (a device, a pipe or a socket); "
                        f"btuf writes only plain files, so write {what} elsewhere")
    named = sidecar_name(out)
    if named is not None:
        raise BtufError(f"{output}: is named like {KIND_NAMES[named]} (.NAME.{named}); write {what} elsewhere")
    kind = kind_of(out)
    if kind is not None and kind == own and (owns is None or owns(out)):
        return
    if kind is not None:
        taught = skill_name(out) if kind == SKILL else None
        raise BtufError(f"{output}: is {KIND_NAMES[kind]}{f' (of the skill {taught})' if taught else ''}; "
                        f"write {what} elsewhere")
    if only_own and os.path.lexists(out) and not _empty_file(out):
        raise BtufError(f"{output}: exists and is not {KIND_NAMES[own]}; write {what} elsewhere (or remove it)")


def _not_plain(path: Path) -> bool:
    """Whether a device, a FIFO or a socket is there (through a link): a write renames a
    new file over it, which would replace ``/dev/null`` itself for root. A folder is no
    such thing (``run --snapshot DIR`` writes into one; a rename over one fails)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False  # nothing there (or a dangling link): a new file
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def _empty_file(path: Path) -> bool:
    try:
        info = os.stat(path)
    except OSError:
        return False
    return stat.S_ISREG(info.st_mode) and info.st_size == 0


def refuse_all(outputs: Sequence[tuple[Optional[Where], str, Optional[str]]],
               inputs: Iterable[tuple[Where, str]]) -> None:
    """``refuse`` for every output of one command, given as (path or None, what, own
    kind); two outputs may not be one file either, nor may one be another's input."""
    inputs = list(inputs)
    given = [(path, what, own) for path, what, own in outputs if path is not None and str(path) != "-"]
    for index, (path, what, own) in enumerate(given):
        refuse(path, what, inputs + [(other, other_what) for other, other_what, _ in given[:index]], own)
