"""The tree's history beside it (``trees/.pick.toml.history``): one JSON line per edit,
undo or run. Edits carry the file's previous bytes, so undo restores them exactly.

The history is append-only and never part of the tree: deleting it loses only undo
and the counts of ``log`` and ``stats``. Each entry's ``after`` is the fingerprint
(length and CRC-32) of the file it left, so undo can tell a hand edit since.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from .cache import fingerprint
from .errors import BtufError
from .store import sidecar, write_atomic


def path_for(tree_path: Path) -> Path:
    return sidecar(tree_path, "history")


def _append(tree_path: Path, entry: dict) -> None:
    """Append one line (callers hold the tree's lock). A line left half-written by a
    killed command is cut off first: its edit never reached the tree file."""
    entry = {"time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **entry}
    line = json.dumps(entry, ensure_ascii=False, separators=(",", ":")) + "\n"
    with open(path_for(tree_path), "a+b") as handle:
        size = handle.seek(0, os.SEEK_END)
        if size:
            handle.seek(size - 1)
            if handle.read(1) != b"\n":
                handle.seek(0)
                handle.truncate(handle.read().rfind(b"\n") + 1)
        handle.write(line.encode("utf-8"))
        handle.flush()
        os.fsync(handle.fileno())


def record_edit(tree_path: Path, command: str, created: list[str], before: str | None, after: str) -> None:
    """Append an edit; call before replacing the file, so a crash in between is detectable."""
    _append(tree_path, {"op": "edit", "command": command, "created": created, "before": before, "after": fingerprint(after)})


def record_run(tree_path: Path, summary: dict) -> None:
    _append(tree_path, {"op": "run", **summary})


def start(tree_path: Path, command: str, text: str, copied_from: str | None = None) -> None:
    """A new tree starts a new history (a copy of a saved tree notes where it came from)."""
    write_atomic(path_for(tree_path), "")
    entry = {"op": "new", "command": command, "after": fingerprint(text)}
    if copied_from:
        entry["from"] = copied_from
    _append(tree_path, entry)


def entries(tree_path: Path) -> list[dict]:
    try:
        text = path_for(tree_path).read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return []
    lines = text.split("\n")
    torn = lines.pop()  # "" after a complete last line; else what a killed command left
    result = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            result.append(json.loads(line))
        except json.JSONDecodeError:
            raise BtufError(f"{path_for(tree_path)}:{number}: damaged history line") from None
    del torn  # never an edit that landed: the tree is replaced only after its line is complete
    return result


def _left(after: str | None, text: str) -> bool:
    """Whether ``text`` is the file an entry left (its ``after``)."""
    if after is not None and len(after) == 64:  # btuf 0.1.0 wrote SHA-256 digests
        import hashlib

        return after == hashlib.sha256(text.encode("utf-8")).hexdigest()
    return after == fingerprint(text)


def undo_stack(items: list[dict]) -> list[int]:
    """Indexes of the edits that are in effect, oldest first."""
    stack: list[int] = []
    for index, item in enumerate(items):
        if item.get("op") == "edit":
            stack.append(index)
        elif item.get("op") == "undo" and stack:
            stack.pop()
        elif item.get("op") == "new":
            stack.clear()
    return stack


def undo(tree_path: Path, current: str, force: bool = False) -> str:
    """Return the text before the last edit in effect, and record the undo."""
    items = entries(tree_path)
    stack = undo_stack(items)
    while stack:
        index = stack.pop()
        item = items[index]
        if force or _left(item.get("after"), current):
            before = item.get("before")
            if before is None:
                break
            _append(tree_path, {"op": "undo", "undid": index, "command": item.get("command", "")})
            return before
        if item.get("before") == current:
            # That edit was recorded but never landed (the writer was killed): skip it.
            _append(tree_path, {"op": "undo", "undid": index, "command": item.get("command", "")})
            continue
        raise BtufError(
            f"{tree_path} was changed outside btuf after `{item.get('command', '?')}`; "
            "undo would lose that change (use --force to undo anyway)"
        )
    raise BtufError(f"{tree_path}: nothing to undo (the tree is as it was created)")
