"""The schema of the state a PyBullet world saves into a world file (``World.save``).

A world file may come from someone else, so every field is checked before anything of it
reaches PyBullet: types, finite numbers, ranges. Bullet's own blob (``bullet``) can only be
checked for being base64 here; btuf restores it first in a child process when this machine
did not write the file (btuf_cli.running.world_check).
"""

from __future__ import annotations

import base64
import binascii
import math

from btuf_cli.api import BtufError

from .robot import FINGER_OPEN, LOWER, UPPER

#: Positions are within this many metres of the origin (as ``btuf world set`` allows).
REACH = 5.0
#: The most bytes a saved Bullet blob may have (a scene's is about 100 kB).
MAX_BLOB = 16 * 1024 * 1024
KEYS = {"bullet", "time", "steps", "contacts", "arm_target", "finger_target", "start", "removed", "bodies",
        "disturb", "handling"}
REQUIRED = ("bullet", "time", "steps", "contacts", "arm_target", "finger_target", "start")
COUNT_LIMIT = 2 ** 63


def _wrong(field: str, should: str):
    raise BtufError(f"the saved PyBullet state's {field} must be {should}")


def _number(value, field: str, low: float = -math.inf, high: float = math.inf) -> float:
    if type(value) not in (int, float) or not (type(value) is float or abs(value) < COUNT_LIMIT) \
            or not math.isfinite(value) or not low <= value <= high:
        bounds = "" if (low, high) == (-math.inf, math.inf) else \
            f" from {low:g} to {high:g}" if high < math.inf else f" of {low:g} or more"
        _wrong(field, f"a finite number{bounds}")
    return float(value)


def _count(value, field: str) -> int:
    if type(value) is not int or not 0 <= value < COUNT_LIMIT:
        _wrong(field, "a count (a whole number, 0 or more)")
    return value


def _list(value, field: str, length: int | None = None) -> list:
    if not isinstance(value, list) or (length is not None and len(value) != length):
        _wrong(field, "a list" if length is None else f"a list of {length}")
    return value


def _position(value, field: str) -> list[float]:
    return [_number(v, f"{field}[{i}]", -REACH, REACH) for i, v in enumerate(_list(value, field, 3))]


def check(state) -> dict:
    """The state's values, checked and converted (BtufError naming the field otherwise)."""
    if not isinstance(state, dict):
        _wrong("state", "an object")
    unknown = sorted(set(state) - KEYS)
    if unknown:
        raise BtufError(f"the saved PyBullet state has an unknown field {unknown[0]!r}")
    missing = [k for k in REQUIRED if k not in state]
    if missing:
        raise BtufError(f"the saved PyBullet state is incomplete: it has no {missing[0]!r}")
    if not isinstance(state["bullet"], str) or len(state["bullet"]) > MAX_BLOB * 4 // 3 + 4:
        _wrong("bullet", "PyBullet's saved state in base64")
    try:
        blob = base64.b64decode(state["bullet"], validate=True)
    except (binascii.Error, ValueError):
        _wrong("bullet", "PyBullet's saved state in base64")
    contacts = {}
    for i, item in enumerate(_list(state["contacts"], "contacts")):
        body, link, force = _list(item, f"contacts[{i}]", 3)
        if type(body) is not int or type(link) is not int or not -1 <= link < 1000 or not 0 <= body < 1000:
            _wrong(f"contacts[{i}]", "[body, link, force] with a body's and a link's number")
        contacts[body, link] = _number(force, f"contacts[{i}][2]", 0.0)
    arm = [_number(v, f"arm_target[{i}]", LOWER[i], UPPER[i])
           for i, v in enumerate(_list(state["arm_target"], "arm_target", 7))]
    start = state["start"]
    if not isinstance(start, dict) or not set(start) <= {"object", "obstacle"}:
        _wrong("start", "an object with the start positions of the object and the obstacle")
    removed = _list(state.get("removed", []), "removed")
    if not set(removed) <= {"obstacle"} or len(removed) != len(set(removed)):
        _wrong("removed", 'a list of the bodies removed: [] or ["obstacle"]')
    if "bodies" in state and not isinstance(state["bodies"], dict):
        _wrong("bodies", "an object")
    out = {
        "blob": blob,
        "time": _number(state["time"], "time", 0.0),
        "steps": _count(state["steps"], "steps"),
        "contacts": contacts,
        "arm": arm,
        "fingers": _number(state["finger_target"], "finger_target", 0.0, FINGER_OPEN),
        "start": {name: _position(pos, f"start[{name!r}]") for name, pos in start.items()},
        "removed": removed,
        "disturb": None,  # absent from world files of btuf 0.1
    }
    if "disturb" in state:
        out["disturb"] = _disturb(state["disturb"])
    out["handling"] = _handling(state["handling"]) if "handling" in state else None  # absent before btuf 0.2
    return out


def _handling(handling) -> dict:
    """How the cube was handled (handling.Handling.save's dict), checked field by field."""
    from .state import FACES

    if not isinstance(handling, dict) or set(handling) != {"held", "released_on_table", "faces", "in_view"}:
        _wrong("handling", "an object of held, released_on_table, faces and in_view")
    for key in ("held", "released_on_table"):
        if not isinstance(handling[key], bool):
            _wrong(f"handling.{key}", "true or false")
    faces = _list(handling["faces"], "handling.faces")
    if not set(faces) <= set(FACES) or len(faces) != len(set(faces)):
        _wrong("handling.faces", f"a list of different faces among {', '.join(FACES)}")
    return {**handling, "in_view": _number(handling["in_view"], "handling.in_view", 0.0)}


def _disturb(disturb) -> dict:
    if not isinstance(disturb, dict) or set(disturb) != {"pending", "started", "slipping"}:
        _wrong("disturb", "an object of pending, started and slipping")
    pending = _list(disturb["pending"], "disturb.pending")
    if not all(type(i) is int and 0 <= i < 10_000 for i in pending) or len(pending) != len(set(pending)):
        _wrong("disturb.pending", "a list of different places in the scene's disturb list")
    started = disturb["started"]
    if not isinstance(started, dict):
        _wrong("disturb.started", "an object of action names and times")
    slipping = _list(disturb["slipping"], "disturb.slipping")
    if len(slipping) not in (0, 2):
        _wrong("disturb.slipping", "[] or [until when, the grip force]")
    return {
        "pending": pending,
        "started": {str(k): _number(v, f"disturb.started[{k!r}]", 0.0) for k, v in started.items()},
        "slipping": [_number(v, f"disturb.slipping[{i}]", 0.0) for i, v in enumerate(slipping)],
    }
