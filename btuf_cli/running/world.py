"""World files: one simulated world kept across runs (``btuf run --world``, ``btuf world``).

In the thesis's loop the simulation keeps running between execution runs: the tree
fails, the operator adapts it, and the next run continues where the last one left the
world. A world file holds that world between btuf commands: which simulator, scene
(and the scene file's fingerprint) and seed it came from, the simulator's own saved
state (``save()``/``restore()``, optional in the simulator interface), the blackboard,
a checksum, and the mark of the machine that wrote it (``world_key``). It is JSON,
written like tree files (a temporary file renamed over it, under the file's lock), with
no history: the tree's history records the runs, together with the world file
(``transaction.record_run``).

A world file may come from someone else, so ``decode`` checks every field (types,
finite numbers, ranges, nesting), the simulator checks its own state (``check_state``),
and a file without this machine's mark is restored in a child process first
(``world_check``): a damaged or crafted file is one line, exit 2, never a crash.

Only the standard library is imported here; py_trees only inside the functions that
move the blackboard, which run next to a simulator anyway.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import traceback
from pathlib import Path

from btuf_cli.document import store
from btuf_cli.running import world_key
from btuf_cli.errors import BtufError

MAGIC = "btuf_world"
FORMAT = 1
KEYS = ("simulator", "scene", "scene_sha256", "seed", "runs", "time", "blackboard", "state")


def scene_fingerprint(scene_path: str | None) -> str | None:
    """The sha256 of a scene file's bytes: a world saved from another version of the
    scene would not fit the bodies the scene builds now."""
    if scene_path is None:
        return None
    return hashlib.sha256(store.read_input(Path(scene_path), "scene file")).hexdigest()


def _body(doc: dict) -> bytes:
    """The canonical bytes the checksum and the mark cover: everything but themselves."""
    body = {k: v for k, v in doc.items() if k not in ("checksum", "mark")}
    return json.dumps(body, sort_keys=True, separators=(",", ":")).encode()


def _checksum(doc: dict) -> str:
    return hashlib.sha256(_body(doc)).hexdigest()


def encode(doc: dict) -> str:
    """The world file's text: canonical JSON (the same world, the same bytes) with a
    checksum, and this machine's mark (``world_key``) where it has a key."""
    doc = {MAGIC: FORMAT, **{k: doc[k] for k in KEYS}}
    body = _body(doc)
    doc["checksum"] = hashlib.sha256(body).hexdigest()
    mark = world_key.mark(body)
    if mark is not None:
        doc["mark"] = mark
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n"


def decode(text: str, where: str) -> dict:
    """Parse and check a world file's text; every problem is one BtufError line that
    names the file and the field."""
    try:
        doc = json.loads(text)
    except RecursionError:
        field = _deep_field(text)
        raise BtufError(f"{where}: the world file's {field or 'data'} is nested too deeply "
                        f"(more than {MAX_DEPTH} levels)") from None
    except ValueError:
        doc = None
    if not isinstance(doc, dict) or MAGIC not in doc:
        raise BtufError(f"{where}: not a btuf world file (truncated, or another file; make one with "
                        f"`btuf world new {where} --scene S`)")
    if type(doc[MAGIC]) is not int or doc[MAGIC] != FORMAT:  # True == 1 in Python: a bool is no format
        raise BtufError(f"{where}: world file format {doc[MAGIC]!r}; this btuf reads format {FORMAT}")
    missing = [k for k in (*KEYS, "checksum") if k not in doc]
    if missing:
        raise BtufError(f"{where}: the world file has no {missing[0]!r}")
    unknown = sorted(set(doc) - {MAGIC, *KEYS, "checksum", "mark"})
    if unknown:
        raise BtufError(f"{where}: the world file has an unknown field {unknown[0]!r}")
    for key in ("checksum", "mark"):
        if key in doc and not _is_hex(doc[key]):
            raise BtufError(f"{where}: the world file's {key} must be 64 hexadecimal digits")
    for key in doc:  # before the checksum, which would nest as deep as the data
        problem = data_problem(doc[key], key)
        if problem:
            raise BtufError(f"{where}: the world file's {problem}")
    if doc["checksum"] != _checksum(doc):
        raise BtufError(f"{where}: the world file is damaged (its checksum does not match; was it edited?)")
    _check_fields(doc, where)
    return doc


def marked(doc: dict) -> bool:
    """Whether this machine wrote the world file (its mark is this machine's): only such
    a file's simulator state is restored without a check in a child process."""
    return "mark" in doc and world_key.verify(_body(doc), doc["mark"])


# --- the schema ---------------------------------------------------------------------------

#: How deep the blackboard and the simulator's state may nest (skills publish flat values).
MAX_DEPTH = 32
#: Seeds, counters: what a 64-bit signed integer holds.
LIMIT = 2 ** 63


def _is_hex(value) -> bool:
    return isinstance(value, str) and len(value) == 64 and all(c in "0123456789abcdef" for c in value)


def _is_count(value, low: int = 0) -> bool:
    return type(value) is int and low <= value < LIMIT


def _is_number(value) -> bool:
    return (type(value) is float and math.isfinite(value)) or (type(value) is int and abs(value) < LIMIT)


def _check_fields(doc: dict, where: str) -> None:
    def wrong(field: str, should: str):
        raise BtufError(f"{where}: the world file's {field} must be {should}")

    if not isinstance(doc["simulator"], str) or not doc["simulator"]:
        wrong("simulator", "a simulator's name")
    if doc["scene"] is not None and not isinstance(doc["scene"], str):
        wrong("scene", "a scene's name or null")
    if doc["scene_sha256"] is not None and not _is_hex(doc["scene_sha256"]):
        wrong("scene_sha256", "64 hexadecimal digits or null")
    if not _is_count(doc["seed"], -LIMIT):
        wrong("seed", "a whole number (a 64-bit integer)")
    if not _is_count(doc["runs"]):
        wrong("runs", "a count (a whole number, 0 or more)")
    if not _is_number(doc["time"]) or doc["time"] < 0:
        wrong("time", "a finite number of seconds, 0 or more")
    for key in ("blackboard", "state"):
        if not isinstance(doc[key], dict):
            wrong(key, "an object")
    _check_shown(doc["state"], wrong)


def data_problem(value, field: str, depth: int = 0, top: str | None = None) -> str | None:
    """What is wrong with JSON data (``field problem``), or None: no number that is not
    finite (JSON has none; Python's parser reads NaN and Infinity), no nesting beyond MAX_DEPTH."""
    top = top or field
    if depth > MAX_DEPTH:
        return f"{top} is nested too deeply (more than {MAX_DEPTH} levels)"
    if isinstance(value, float) and not math.isfinite(value):
        return f"{field} must be a finite number, not {value}"
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, item in items:
        problem = data_problem(item, f"{field}[{key!r}]" if isinstance(key, str) else f"{field}[{key}]", depth + 1, top)
        if problem:
            return problem
    return None


def _check_shown(state: dict, wrong) -> None:
    """The parts of a simulator's state that `btuf world show` prints without the simulator."""
    if "facts" in state and not (isinstance(state["facts"], dict)
                                 and all(isinstance(v, bool) for v in state["facts"].values())):
        wrong("state['facts']", "an object of true or false")
    bodies = state.get("bodies", {})
    if not isinstance(bodies, dict):
        wrong("state['bodies']", "an object")
    for name, body in bodies.items():
        field = f"state['bodies'][{name!r}]"
        if not isinstance(body, dict):
            wrong(field, "an object")
        for key in ("position", "orientation", "joints", "gripper", "fingers"):
            if key in body and not (isinstance(body[key], list) and all(map(_is_number, body[key]))):
                wrong(f"{field}[{key!r}]", "a list of finite numbers")
        if "moved" in body and not _is_number(body["moved"]):
            wrong(f"{field}['moved']", "a finite number")
        if "removed" in body and not isinstance(body["removed"], bool):
            wrong(f"{field}['removed']", "true or false")


def _deep_field(text: str) -> str | None:
    """The top-level field of a world file's text where nesting first goes beyond MAX_DEPTH."""
    depth, key, last, inside, escaped, start = 0, None, None, False, False, 0
    for i, ch in enumerate(text):
        if inside:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                inside = False
                last = text[start + 1:i] if depth == 1 else last
        elif ch == '"':
            inside, start = True, i
        elif ch == ":" and depth == 1:
            key = last
        elif ch in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                return key
        elif ch in "]}":
            depth -= 1
    return key


def read(path: Path) -> dict | None:
    """The world a file holds, or None when there is no such file (a new world)."""
    if path.is_symlink() and not path.exists():
        raise BtufError(f"{path}: a symbolic link to {os.readlink(path)}, which does not exist (fix the link, or "
                        f"make the world it points at with `btuf world new {path} --scene S`)")
    if not path.exists():
        return None
    hint = f"make one with `btuf world new {path} --scene S`"
    return decode(store.read_text(path, "world", hint), str(path))


def read_existing(path: Path) -> dict:
    """The world a file holds, for a command that only reads it (it starts no new world)."""
    doc = read(path)
    if doc is None:
        raise BtufError(f"--world {path}: no such world file (make one with `btuf world new {path} --scene S`, "
                        "or run a tree with --world)")
    return doc


def refuse_read_only(path: Path) -> None:
    """A world file without write permission is kept as it is, like a read-only tree."""
    store.refuse_read_only(path, path, "continue or change the world")


def write(path: Path, doc: dict) -> None:
    """Replace the world file atomically (the caller holds its lock)."""
    store.write_atomic(store.target(path), encode(doc))


def supports(sim) -> bool:
    return callable(getattr(sim, "save", None)) and callable(getattr(sim, "restore", None))


def require(sim, simulator: str) -> None:
    if not supports(sim):
        raise BtufError(f"simulator {simulator!r} cannot save and restore its world (no save/restore); "
                        "run without --world")


def agree(doc: dict, where: str, given: dict) -> tuple[str, str | None, int]:
    """The simulator, scene and seed of a command that continues the world ``doc``: the
    world file says where it came from, and the options the user gave (``given``: name →
    value, of simulator, scene and seed) may only agree. A scene's name is compared later,
    once it is resolved (``fits``)."""
    if "seed" in given and given["seed"] != doc["seed"]:
        raise BtufError(f"{where}: a world of seed {doc['seed']}, not {given['seed']} (leave out --seed)")
    if "simulator" in given and given["simulator"] != doc["simulator"]:
        raise BtufError(f"{where}: a world of simulator {doc['simulator']!r}, not {given['simulator']!r}")
    return doc["simulator"], given.get("scene", doc["scene"]), doc["seed"]


def fits(doc: dict, where: str, simulator: str, scene_name: str | None, scene_path: str | None) -> None:
    """Refuse a world from another simulator or another version of its scene."""
    if doc["simulator"] != simulator:
        raise BtufError(f"{where}: a world of simulator {doc['simulator']!r}, not {simulator!r}")
    if doc["scene"] != scene_name:
        raise BtufError(f"{where}: a world of scene {doc['scene']!r}, not {scene_name!r} (leave out --scene)")
    if doc["scene_sha256"] != scene_fingerprint(scene_path):
        raise BtufError(f"{where}: the scene {scene_name!r} changed since this world was saved; "
                        f"start a new world (`btuf world new {where} --scene {scene_name}`)")


def _json_safe(value) -> bool:
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError):
        return False
    return True


def blackboard() -> dict:
    """The py_trees blackboard's JSON-able entries (skills publish outcomes and history there)."""
    from py_trees.blackboard import Blackboard

    return {k: Blackboard.storage[k] for k in sorted(Blackboard.storage) if _json_safe(Blackboard.storage[k])}


def capture(sim, simulator: str, scene_name: str | None, scene_path: str | None, seed: int, runs: int) -> dict:
    """The world as it is now, ready for ``write``."""
    from btuf_cli.errors import SimulatorError

    try:
        state = sim.save()
    except BtufError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise SimulatorError(f"the simulator failed in save(): {type(exc).__name__}: {exc}") from None
    if not _json_safe(state):
        raise SimulatorError("the simulator's save() returned data that is not JSON")
    clock = float(getattr(sim, "time", 0.0))
    return {"simulator": simulator, "scene": scene_name, "scene_sha256": scene_fingerprint(scene_path),
            "seed": seed, "runs": runs, "time": round(clock, 9) if math.isfinite(clock) else 0.0,
            "blackboard": blackboard(), "state": state}


def restore(sim, doc: dict, scene_path: str | None, where: str, no_plugins: bool = False) -> None:
    """Put ``sim`` and the blackboard in the world ``doc`` holds (after a cleared blackboard).
    A file this machine did not write is checked first: by the simulator's own
    ``check_state`` (optional), then by restoring it in a child process (``world_check``),
    whose saved world is then restored here."""
    from py_trees.blackboard import Blackboard

    from btuf_cli.errors import SimulatorError

    state = doc["state"]
    if not marked(doc):
        from btuf_cli.running import world_check

        check_state(sim, doc, where)
        state = world_check.check(doc, scene_path, where, no_plugins)  # as the child saved it
    Blackboard.clear()
    try:
        sim.restore(scene_path, doc["seed"], state)
    except BtufError as exc:
        if exc.code == 2:
            raise BtufError(f"{where}: {exc}") from None
        raise
    except Exception as exc:  # noqa: BLE001
        raise SimulatorError(f"the simulator failed in restore(): {type(exc).__name__}: {exc}",
                             traceback.format_exc()) from None
    for key, value in doc["blackboard"].items():
        Blackboard.set(key, value)


def check_state(sim, doc: dict, where: str) -> None:
    """The simulator's own check of its saved state (``check_state``, optional), as one line."""
    check = getattr(sim, "check_state", None)
    if not callable(check):
        return
    try:
        check(doc["state"])
    except BtufError as exc:
        raise BtufError(f"{where}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - a state the check cannot even look at is damaged
        raise BtufError(f"{where}: the simulator's saved state is damaged ({type(exc).__name__})") from None


def begin(sim, doc: dict | None, scene_path: str | None, seed: int, where: str | None, no_plugins: bool = False,
          overrides: dict | None = None) -> None:
    """The world a command starts in: the one a world file holds (``doc``, read from
    ``where``), else a new one from the scene, the seed and the ``overrides``."""
    if doc is not None:
        restore(sim, doc, scene_path, where, no_plugins)
    else:
        start(sim, scene_path, seed, overrides)


def start(sim, scene_path: str | None, seed: int, overrides: dict | None = None) -> None:
    """A new world: the scene as ``reset`` builds it (with ``overrides``, only passed when
    there are some: simulators need not take them), with a cleared blackboard."""
    from py_trees.blackboard import Blackboard

    from btuf_cli.errors import SimulatorError

    Blackboard.clear()
    try:
        sim.reset(scene_path, seed, overrides) if overrides else sim.reset(scene_path, seed)
    except BtufError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise SimulatorError(f"the simulator failed in reset(): {type(exc).__name__}: {exc}",
                             traceback.format_exc()) from None
