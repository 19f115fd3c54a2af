"""The learned-skill file: TOML data that a movement primitive and its facts are made of.

Loading one runs no code: it is parsed with ``tomllib`` and checked field by field, so
a malformed file is refused with its name and the field. The README's "Teaching a skill
by demonstration" documents every key. Pure Python: the registry reads these files on
every listing, without numpy.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

from btuf_cli.document import schema
from btuf_cli.document.store import read_input
from btuf_cli.errors import BtufError
from btuf_cli.learning.frames import FRAMES

FORMAT = "btuf-learned-skill"
VERSION = 1
KIND = "cartesian-dmp"
SUFFIX = ".toml"
NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\Z")
FACT = re.compile(r"^!?[A-Za-z_][A-Za-z0-9_]*\Z")
GRIPPER_ACTIONS = ("open", "close")


#: The trees the command works on (``beside``): the skills/ folder beside each is searched
#: first, so that `btuf run DIR/TREE` finds the skills that came with the tree from any folder.
_trees: list[Path] = []
#: The folders a worker process was handed (``pin``), in place of its own.
_pinned: list[Path] = []


def beside(trees) -> None:
    """Make the skills/ folder beside each of ``trees`` a skill folder (before the others)
    for the rest of this command; ``beside(())`` forgets them."""
    _trees[:] = [Path(os.path.abspath(Path(tree))).parent for tree in trees]
    _pinned.clear()


def tree_folders() -> list[Path]:
    """The folders of the command's trees (``beside``)."""
    return list(_trees)


def pin(found) -> None:
    """Use exactly the folders ``found`` (a worker: those of the command that started it)."""
    _pinned[:] = [Path(f) for f in found]


def folders(cwd: str | None = None) -> list[Path]:
    """The skill folders, in order: skills/ beside the command's tree (each tree's, in the
    order given), ./skills/, then every folder in BTUF_SKILLS_PATH; each once. A tree in the
    current folder adds nothing."""
    if _pinned and cwd is None:
        return list(_pinned)
    here = Path(cwd or os.getcwd())
    found = [tree / "skills" for tree in _trees] + [here / "skills"]
    for part in os.environ.get("BTUF_SKILLS_PATH", "").split(os.pathsep):
        if part:
            found.append(Path(part) if os.path.isabs(part) else here / part)
    unique = []
    for folder in found:
        real = Path(os.path.abspath(folder))
        if real not in unique:
            unique.append(real)
    return unique


def files(cwd: str | None = None) -> list[Path]:
    """Every learned-skill file in the skill folders (sorted by name within a folder)."""
    out = []
    for folder in folders(cwd):
        try:
            names = sorted(os.listdir(folder))
        except OSError:
            continue
        out += [folder / n for n in names if n.endswith(SUFFIX) and not n.startswith(".")]
    return out


def _field(where, key):
    return f"{where}: field {key}"


def _numbers(data, key, where, count=None, prefix="") -> list:
    value = data.get(key)
    key = prefix + key
    if not isinstance(value, list) or (count is not None and len(value) != count) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
        size = f"{count} " if count is not None else ""
        raise BtufError(f"{_field(where, key)} must be a list of {size}finite numbers")
    return [float(v) for v in value]


def _number(data, key, where, positive=True, prefix="") -> float:
    value = data.get(key)
    key = prefix + key
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or (
            positive and value <= 0):
        raise BtufError(f"{_field(where, key)} must be a {'positive ' if positive else ''}number")
    return float(value)


def _text(data, key, where, default=None) -> str:
    value = data.get(key, default)
    if not isinstance(value, str):
        raise BtufError(f"{_field(where, key)} must be a string")
    return value


def _facts(data, key, where) -> list:
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, str) and FACT.match(v) for v in value):
        raise BtufError(f"{_field(where, key)} must be a list of fact names (Name or !Name)")
    return list(value)


def check(doc: dict, where: str) -> dict:
    """The file's data, checked; BtufError naming the file and the field otherwise."""
    if doc.get("format") != FORMAT:
        raise BtufError(f"{_field(where, 'format')} must be {FORMAT!r} (is this a learned-skill file?)")
    if doc.get("version") != VERSION:
        raise BtufError(f"{_field(where, 'version')}: version {doc.get('version')!r} (this btuf reads {VERSION})")
    name = _text(doc, "name", where)
    if not NAME.match(name):
        raise BtufError(f"{_field(where, 'name')}: {name!r} is no skill name (letters, digits and _)")
    _text(doc, "description", where, "")
    _text(doc, "simulator", where)
    frame = _text(doc, "frame", where)
    if frame not in FRAMES:
        raise BtufError(f"{_field(where, 'frame')}: {frame!r} is no frame ({' or '.join(FRAMES)})")
    if frame == "object":
        _text(doc, "body", where)
    for key in ("requires", "achieves", "violates"):
        _facts(doc, key, where)
    mp = doc.get("primitive")
    if not isinstance(mp, dict):
        raise BtufError(f"{_field(where, 'primitive')} must be a table")
    if mp.get("kind") != KIND:
        raise BtufError(f"{_field(where, 'primitive.kind')} must be {KIND!r}")
    for key in ("execution_time", "alpha_y", "beta_y"):
        _number(mp, key, where, prefix="primitive.")
    n = mp.get("n_weights_per_dim")
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 1000:
        raise BtufError(f"{_field(where, 'primitive.n_weights_per_dim')} must be a whole number from 1 to 1000")
    _numbers(mp, "start", where, 7, "primitive.")
    goal = _numbers(mp, "goal", where, 7, "primitive.")
    if not 0.9 < math.sqrt(sum(v * v for v in goal[3:])) < 1.1:
        raise BtufError(f"{_field(where, 'primitive.goal')}: its orientation is no unit quaternion")
    _numbers(mp, "weights", where, 6 * n, "primitive.")
    gripper = doc.get("gripper", {"events": []})
    events = gripper.get("events") if isinstance(gripper, dict) else None
    if not isinstance(events, list):
        raise BtufError(f"{_field(where, 'gripper.events')} must be a list of {{t, action}} tables")
    for event in events:
        if not isinstance(event, dict) or event.get("action") not in GRIPPER_ACTIONS:
            raise BtufError(f"{_field(where, 'gripper.events')}: each needs action = \"open\" or \"close\"")
        _number(event, "t", where, positive=False, prefix="gripper.events.")
    return doc


def read(path: Path) -> dict:
    """A learned-skill file, parsed and checked (no code runs)."""
    where = str(path)
    data = read_input(path, "learned-skill file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise BtufError(f"{where}: not a text file (a learned skill is TOML)") from None
    return check(schema.toml_doc(text, where), where)


def dumps(doc: dict) -> str:
    """The file's text: the same data gives the same bytes."""
    import tomli_w

    head = ("# A skill learned from demonstration by `btuf teach` (btuf-learned-skill format 1).\n"
            "# Data only: btuf registers it from ./skills/ or BTUF_SKILLS_PATH; loading it runs no code.\n")
    return head + tomli_w.dumps(doc)
