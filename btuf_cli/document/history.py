"""The tree's history beside it (``trees/.pick.toml.history``): one JSON line per edit,
undo or run, so that undo restores earlier versions byte for byte and ``log``/``stats``
count what was done.

Entries that change the tree (``new``, ``edit``, ``undo``, ``redo``) carry the
fingerprints (length and CRC-32) of the file before (``prior``) and after (``after``)
the change; edits, undos and redos also carry what taking them back needs: the
previous file's text (``before``), or for large trees a diff against the new text
(``before_diff``), so a history grows with the changes, not with the tree. An undo
takes back the last edit or redo in effect, a redo the last undo; a new edit drops
what could be redone (``stacks``). The history and the file move together through
``transaction.py``; ``recover`` and ``entries`` settle what a crashed writer left:

- a last line cut off by a crash is dropped (its change never reached the file);
- a last change whose ``after`` is not the file, while its ``prior`` is, never reached
  the file either (the writer died between writing this line and renaming the tree):
  it is dropped too;
- the history of a tree starts at its last ``new`` entry (``new --force`` appends one
  and then cuts off what came before).
"""

from __future__ import annotations

import contextlib
import json
import os
import time
import zlib
from pathlib import Path

from btuf_cli.document.cache import fingerprint
from btuf_cli.errors import BtufError
from btuf_cli.document.store import os_error, read_input, sidecar, write_all

#: Entries that change the tree file.
CHANGES = ("new", "edit", "undo", "redo")
#: Trees whose previous text is stored as a diff rather than in full.
DIFF_MIN_BYTES = 64 * 1024


def path_for(tree_path: Path) -> Path:
    return sidecar(tree_path, "history")


# --- reading ------------------------------------------------------------------


class _Line:
    __slots__ = ("offset", "entry", "complete")

    def __init__(self, offset: int, entry: dict | None, complete: bool):
        self.offset, self.entry, self.complete = offset, entry, complete


def _parse(raw: bytes, where: Path, number: int) -> dict:
    try:
        entry = json.loads(raw.decode("utf-8", errors="replace"))
    except (ValueError, RecursionError):
        raise BtufError(f"{where}:{number}: damaged history line (not JSON); "
                        "delete the history to start a new one (the tree itself is fine)") from None
    if not isinstance(entry, dict):
        raise BtufError(f"{where}:{number}: damaged history line (not a JSON object); "
                        "delete the history to start a new one (the tree itself is fine)")
    return entry


def _read_lines(tree_path: Path) -> tuple[list[_Line], int]:
    """Every line with its byte offset, and the file's size. A last line without its
    newline is kept when it is a whole entry (a hand edit) and marked torn otherwise."""
    where = path_for(tree_path)
    if not os.path.lexists(where):
        return [], 0
    # btuf's own file, which grows with every edit: a plain file only, but of any size
    data = read_input(where, "history", folder=f"history of {tree_path.name}", bounded=False)
    lines: list[_Line] = []
    offset = 0
    pieces = data.split(b"\n")
    last = pieces.pop()  # b"" when the file ends with a newline
    for number, raw in enumerate(pieces, 1):
        if raw.strip():
            lines.append(_Line(offset, _parse(raw, where, number), True))
        offset += len(raw) + 1
    if last.strip():
        try:
            entry = _parse(last, where, len(pieces) + 1)
        except BtufError:
            entry = None  # what a killed writer left half-written
        lines.append(_Line(offset, entry, False))
    return lines, len(data)


def _fingerprint_of(tree_path: Path) -> str | None:
    if not os.path.exists(tree_path):
        return None
    try:
        text = read_input(tree_path, "tree").decode("utf-8", errors="replace")
    except BtufError:
        return "unreadable"
    return fingerprint(text)


def _prior(entry: dict) -> str | None | bool:
    """The fingerprint of the file before a change; False when the entry does not say."""
    if "prior" in entry:
        return entry["prior"]
    if entry.get("op") == "edit" and isinstance(entry.get("before"), str):
        return fingerprint(entry["before"])  # histories written before ``prior`` existed
    return False


def _unlanded(lines: list[_Line], current: str | None, tree_path: Path) -> int | None:
    """The index of a last change that never reached the file (or a torn last line)."""
    if lines and lines[-1].entry is None:
        return len(lines) - 1
    if lines and lines[-1].entry.get("op") == "run" and _world_unlanded(lines[-1].entry.get("world"), tree_path):
        return len(lines) - 1
    for index in range(len(lines) - 1, -1, -1):
        entry = lines[index].entry
        if entry.get("op") in CHANGES:
            if entry.get("after") != current and _prior(entry) is not False and _prior(entry) == current:
                return index
            return None
    return None


def pending_world(world, tree_path) -> str:
    """Where a run with ``--world`` leaves its new world until it is installed: beside the
    world file, named after the tree (``.WORLD.CRC.pending``, ``transaction.record_run``)."""
    world = os.path.abspath(world)
    crc = zlib.crc32(os.fsencode(os.path.abspath(tree_path)))
    return os.path.join(os.path.dirname(world), f".{os.path.basename(world)}.{crc:08x}.pending")


def _world_unlanded(world, tree_path: Path) -> bool:
    """Whether a run with ``--world`` died before its world file was installed: the new
    world it prepared is still waiting beside the file (``transaction.record_run``). The
    history is anyone's to write, so only a file of the name btuf gives this tree's
    pending world counts (and is ever removed), not any file an entry names."""
    if not isinstance(world, dict) or not isinstance(world.get("file"), str) or not world["file"]:
        return False
    pending = world.get("pending")
    return pending == pending_world(world["file"], tree_path) and os.path.lexists(pending)


def _settled(lines: list[_Line], cut: int | None) -> list[dict]:
    """The entries as they stand: without a change that never landed, from the last ``new`` on."""
    if cut is not None:
        lines = lines[:cut] + lines[cut + 1:]
    items = [line.entry for line in lines]
    start = max((i for i, item in enumerate(items) if item.get("op") == "new"), default=0)
    return items[start:]


def entries(tree_path: Path) -> list[dict]:
    """The history as it stands for the file now: from the tree's last ``new`` on, without
    a change that never reached the file (see the module's docstring)."""
    lines, _ = _read_lines(tree_path)
    return _settled(lines, _unlanded(lines, _fingerprint_of(tree_path), tree_path))


def recover(tree_path: Path) -> list[dict]:
    """Settle what an interrupted writer left (callers hold the tree's lock): cut off a
    torn last line or a change that never landed, end a whole last line with its newline,
    drop the history before the last ``new``. Returns the entries as they then stand
    (what ``entries`` would read), so a writer reads the history once."""
    lines, size = _read_lines(tree_path)
    if not lines:
        return []
    cut = _unlanded(lines, _fingerprint_of(tree_path), tree_path)
    if cut is not None and cut == len(lines) - 1:
        world = (lines[cut].entry or {}).get("world")
        if lines[cut].offset == 0:  # an empty history is no history: as before that command
            _remove(path_for(tree_path))
            lines = []
        else:
            truncate(tree_path, lines[cut].offset)
            lines.pop()
        if _world_unlanded(world, tree_path):  # only after the cut: dying here leaves the run dropped all the same
            with contextlib.suppress(OSError):
                os.unlink(world["pending"])
        if not lines:
            return []
        cut = None
    elif not lines[-1].complete:
        _write_end(tree_path, b"\n")
    if any(line.entry.get("op") == "new" for line in lines[1:]):
        compact(tree_path)  # a ``new --force`` that died before cutting off the old history
    return _settled(lines, cut)


# --- writing ------------------------------------------------------------------


def _line(entry: dict) -> bytes:
    entry = {"time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **entry}
    text = json.dumps(entry, ensure_ascii=False, separators=(",", ":"))
    try:
        return text.encode("utf-8") + b"\n"
    except UnicodeEncodeError:  # a file name that is not UTF-8: keep it, escaped
        return json.dumps(entry, separators=(",", ":")).encode("ascii") + b"\n"


def _write_end(tree_path: Path, data: bytes) -> tuple[int, bool]:
    """Append ``data`` and sync; returns the offset it was written at and whether this
    created the history (so that taking it back removes the file again)."""
    where = path_for(tree_path)
    created = not os.path.lexists(where)
    try:
        fd = os.open(where, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_CLOEXEC, 0o666)
    except IsADirectoryError:
        raise BtufError(f"{where}: is a folder, not btuf's history of {tree_path.name}") from None
    except OSError as exc:
        raise os_error(where, exc, "write the history") from None
    try:
        offset = os.lseek(fd, 0, os.SEEK_END)
        try:
            write_all(fd, data)
            os.fsync(fd)
        except BaseException as exc:
            _cut(fd, offset)
            if created:
                _remove(where)
            if isinstance(exc, OSError):
                raise os_error(where, exc, "write the history") from None
            raise
    finally:
        os.close(fd)
    return offset, created


def _remove(where: Path) -> None:
    try:
        os.unlink(where)
    except OSError:
        pass


def _cut(fd: int, offset: int) -> None:
    try:
        os.ftruncate(fd, offset)
        os.fsync(fd)
    except OSError:
        pass  # the next command's ``recover`` cuts it: the file still is as it was


def append(tree_path: Path, entry: dict) -> tuple[int, bool]:
    """Append one entry (callers hold the tree's lock); returns the mark ``take_back`` needs."""
    return _write_end(tree_path, _line(entry))


def take_back(tree_path: Path, mark: tuple[int, bool]) -> None:
    """Undo an ``append`` whose change did not happen: cut the entry off, and remove the
    history again if that entry created it."""
    offset, created = mark
    if created:
        _remove(path_for(tree_path))
    else:
        truncate(tree_path, offset)


def truncate(tree_path: Path, offset: int) -> None:
    """Cut the history back to ``offset``."""
    where = path_for(tree_path)
    try:
        fd = os.open(where, os.O_WRONLY | os.O_CLOEXEC)
    except OSError:
        return
    try:
        _cut(fd, offset)
    finally:
        os.close(fd)


def compact(tree_path: Path) -> None:
    """After ``new`` replaced a tree: keep only the history from that ``new`` on."""
    from btuf_cli.document.store import write_atomic

    lines, size = _read_lines(tree_path)
    starts = [line.offset for line in lines if line.entry and line.entry.get("op") == "new"]
    if not starts or starts[-1] == 0:
        return
    try:
        with open(path_for(tree_path), "rb") as handle:
            handle.seek(starts[-1])
            rest = handle.read()
        write_atomic(path_for(tree_path), rest.decode("utf-8", errors="surrogateescape"))
    except (OSError, BtufError, UnicodeError):
        pass  # ``entries`` starts at the last ``new`` anyway


def edit_entry(command: str, created: list[str], before: str, after: str, counters: dict | None = None) -> dict:
    """What an edit records: how to get ``before`` back from ``after``, and the id counters
    it moved on (``counters``: also those of nodes it made but does not print, such as an
    attached copy's), so that no later edit hands those ids out again."""
    entry = {"op": "edit", "command": command, "created": created, **restorable(before, after)}
    if counters:
        entry["counters"] = counters
    return entry


def restorable(before: str, after: str) -> dict:
    """What taking a change back needs: the text before it, or for large trees a diff
    from the text after it (``before_diff``)."""
    if len(before) >= DIFF_MIN_BYTES:
        return {"before_diff": diff(after, before)}
    return {"before": before}


def run_entry(summary: dict) -> dict:
    return {"op": "run", **summary}


# --- diffs of large trees ---------------------------------------------------------


def _blocks(text: str) -> list[str]:
    """A tree file cut before each ``[nodes.…]`` table: every block is unique (its header
    names the node), so two versions diff quickly and exactly."""
    parts = text.split("\n[")
    return [parts[0]] + ["\n[" + p for p in parts[1:]]


def diff(new: str, old: str) -> list:
    """Hunks ``[start, end, text]`` that turn ``new``'s blocks into ``old``."""
    from difflib import SequenceMatcher

    a, b = _blocks(new), _blocks(old)
    matcher = SequenceMatcher(None, a, b, autojunk=False)
    return [[i1, i2, "".join(b[j1:j2])] for tag, i1, i2, j1, j2 in matcher.get_opcodes() if tag != "equal"]


def patch(new: str, hunks) -> str:
    """The text a ``diff`` was taken from."""
    blocks = _blocks(new)
    pieces, at = [], 0
    for start, end, text in hunks:
        pieces.append("".join(blocks[at:start]))
        pieces.append(text)
        at = end
    pieces.append("".join(blocks[at:]))
    return "".join(pieces)


# --- undo ---------------------------------------------------------------------


def _left(after: str | None, text: str) -> bool:
    """Whether ``text`` is the file an entry left (its ``after``)."""
    if after is not None and len(after) == 64:  # btuf 0.1.0 wrote SHA-256 digests
        import hashlib

        return after == hashlib.sha256(text.encode("utf-8")).hexdigest()
    return after == fingerprint(text)


def stacks(items: list[dict]) -> tuple[list[int], list[int]]:
    """Indexes of the changes undo takes back (edits and redos in effect, oldest first)
    and of the undos redo takes back (the last undone first on top), as in every editor:
    a new edit drops what could be redone."""
    undo: list[int] = []
    redo: list[int] = []
    for index, item in enumerate(items):
        op = item.get("op")
        if op == "edit":
            undo.append(index)
            redo.clear()
        elif op == "undo" and undo:
            undo.pop()
            redo.append(index)
        elif op == "redo" and redo:
            redo.pop()
            undo.append(index)
        elif op == "new":
            undo.clear()
            redo.clear()
    return undo, redo


def undo_stack(items: list[dict]) -> list[int]:
    """Indexes of the changes that undo takes back, oldest first."""
    return stacks(items)[0]


def did(item: dict) -> str:
    """The edit command a change in effect stands for (a redo's: the edit it redid)."""
    if item.get("op") == "redo":
        return item.get("redid_command", "")
    return item.get("command", "")


def _restore(tree_path: Path, item: dict, current: str, force: bool, what: str, tell: str) -> str:
    """The text before ``item`` (an edit, undo or redo), after checking that ``current``
    is what it left (unless ``force``)."""
    landed = _left(item.get("after"), current)
    if not landed and not force:
        raise BtufError(f"{tree_path} was changed outside btuf after {tell}; "
                        f"{what} would lose that change (use --force to {what} anyway)")
    where = f"{path_for(tree_path)}: the entry of {tell}"
    if "before_diff" in item:
        if not landed:
            raise BtufError(f"{where} holds a diff against the file it left, which was changed by hand since; "
                            f"{what} cannot rebuild the earlier version from the changed file")
        try:
            before = patch(current, item["before_diff"])
        except (TypeError, ValueError, IndexError):
            raise BtufError(f"{where} has a damaged diff") from None
    else:
        before = item.get("before")
    if not isinstance(before, str):
        raise BtufError(f"{where} holds no earlier version of the tree (damaged history)")
    return before


def undo(tree_path: Path, current: str, force: bool = False, items: list[dict] | None = None) -> tuple[str, dict]:
    """The text before the last change in effect, and the entry that records its undo
    (with what redo needs; the caller adds its ``command``). The text is checked by the
    caller (it must parse as a tree) before it is written."""
    items = entries(tree_path) if items is None else items
    stack = stacks(items)[0]
    if not stack:
        raise BtufError(f"{tree_path}: nothing to undo (the tree is as it was created)")
    index = stack[-1]
    command = did(items[index])
    before = _restore(tree_path, items[index], current, force, "undo", f"`{command or '?'}`")
    return before, {"op": "undo", "undid": index, "undid_command": command, **restorable(current, before)}


def redo(tree_path: Path, current: str, force: bool = False, items: list[dict] | None = None) -> tuple[str, dict]:
    """The text the last undo took back, and the entry that records its redo (with what
    a later undo needs; the caller adds its ``command``)."""
    items = entries(tree_path) if items is None else items
    stack = stacks(items)[1]
    if not stack:
        raise BtufError(f"{tree_path}: nothing to redo (no undo since the last edit)")
    index = stack[-1]
    item = items[index]
    command = item.get("undid_command")
    if command is None or ("before" not in item and "before_diff" not in item):
        raise BtufError(f"{tree_path}: the last undo was recorded by an older btuf, "
                        "without what redo needs; it cannot be redone")
    before = _restore(tree_path, item, current, force, "redo", f"the undo of `{command or '?'}`")
    return before, {"op": "redo", "redid": index, "redid_command": command, **restorable(current, before)}


def spent(items: list[dict]) -> dict[str, int]:
    """The highest number of each id prefix that an edit since the last ``new`` handed out
    (its ``counters``, and the ids it ``created``): new ids count on from there, so an id
    that undo took away is never handed out again."""
    highest: dict[str, int] = {}
    for item in items:
        if item.get("op") != "edit":
            continue
        counters = item.get("counters")
        if isinstance(counters, dict):
            for prefix, number in counters.items():
                if isinstance(number, int) and not isinstance(number, bool) and 0 <= number < 2**63 - 1:
                    highest[prefix] = max(highest.get(prefix, 0), number)
        created = item.get("created")
        if not isinstance(created, list):
            continue
        for node_id in created:
            if not isinstance(node_id, str):
                continue
            prefix = node_id.rstrip("0123456789")
            digits = node_id[len(prefix):]
            if prefix and digits and digits.isascii() and len(digits) < 19:
                highest[prefix] = max(highest.get(prefix, 0), int(digits))
    return highest
