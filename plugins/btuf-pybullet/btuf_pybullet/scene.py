"""Load and validate a scene TOML file.

A scene file is user input, so every problem becomes one ``BtufError`` line that
names the file and the key, never a traceback. The schema below is the single
source of truth for keys, types, ranges and defaults; README.md documents it.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

from __future__ import annotations

import math
import os
import tomllib
from types import SimpleNamespace

from btuf_cli.api import BtufError
from btuf_cli.document.store import read_input

FORMAT = 1

# kind, default (None = required), (low, high) bounds for numbers / elements
_F = "float"
_SCHEMA: dict[str, dict[str, tuple]] = {
    "": {
        "format": ("int", None, (1, 1)),
        "name": ("str", None, None),
        "description": ("str", "", None),
        "disturb": ("strlist", [], None),  # disturbances during every run (DISTURBANCES)
    },
    "physics": {
        "rate_hz": ("int", 240, (60, 2000)),
        "steps_per_tick": ("int", 8, (1, 100)),
        "gravity": (_F, 9.81, (0.0, 50.0)),
    },
    "plane": {"urdf": ("str", "plane.urdf", None)},
    "pedestal": {
        "size": ("vec3", [0.24, 0.24, 0.15], (0.01, 2.0)),
        "position": ("vec3", [-0.04, 0.0, 0.075], (-5.0, 5.0)),
        "color": ("rgba", [0.3, 0.3, 0.3, 1.0], (0.0, 1.0)),
    },
    "robot": {
        "urdf": ("str", "franka_panda/panda.urdf", None),
        "base": ("vec3", [0.0, 0.0, 0.15], (-5.0, 5.0)),
        "start": ("choice", "tucked", ("tucked", "home")),
        "tucked": ("vec7", [0.0, 1.8, 1.4, -1.6, -1.1, 0.3, 0.785], (-3.9, 3.9)),
        "home": ("vec7", [0.0, -0.38, 0.0, -1.466, 0.0, 1.087, 0.785], (-3.9, 3.9)),
        "grip_force": (_F, 40.0, (1.0, 200.0)),
    },
    "table": {
        "urdf": ("str", "table/table.urdf", None),
        "position": ("vec3", [0.95, 0.0, 0.0], (-5.0, 5.0)),
        "friction": (_F, 1.0, (0.0, 5.0)),
    },
    "object": {
        "urdf": ("str", "cube_small.urdf", None),
        "size": (_F, 0.05, (0.01, 0.2)),
        "mass": (_F, 0.1, (0.001, 5.0)),
        "friction": (_F, 1.0, (0.0, 5.0)),
        "xy": ("vec2", [0.46, 0.0], (-5.0, 5.0)),
        "yaw": (_F, 0.0, (-math.pi, math.pi)),
        "color": ("rgba", [0.95, 0.75, 0.1, 1.0], (0.0, 1.0)),
    },
    "object.randomize": {
        "x": ("range", [0.0, 0.0], (-0.5, 0.5)),
        "y": ("range", [0.0, 0.0], (-0.5, 0.5)),
        "yaw": ("range", [0.0, 0.0], (-math.pi, math.pi)),
    },
    "obstacle": {
        "probability": (_F, 1.0, (0.0, 1.0)),
        "size": ("vec3", [0.04, 0.05, 0.10], (0.005, 0.5)),
        "mass": (_F, 0.2, (0.001, 5.0)),
        "friction": (_F, 0.8, (0.0, 5.0)),
        "gap": ("range", [0.01, 0.025], (0.0, 0.5)),
        "lateral": ("range", [-0.015, 0.015], (-0.5, 0.5)),
        "yaw": ("range", [-0.15, 0.15], (-math.pi / 2, math.pi / 2)),
        "color": ("rgba", [0.8, 0.15, 0.15, 1.0], (0.0, 1.0)),
    },
    "inspection": {
        "position": ("vec3", [0.40, 0.0, 0.85], (-5.0, 5.0)),
        "camera": ("vec3", [0.40, 0.60, 0.85], (-5.0, 5.0)),
        "yaw": (_F, 1.4, (0.0, 2.5)),
        "tilt": (_F, 0.5, (0.0, 1.2)),
    },
    "camera": {
        "target": ("vec3", [0.35, 0.0, 0.55], (-10.0, 10.0)),
        "distance": (_F, 1.9, (0.1, 20.0)),
        "yaw": (_F, -30.0, (-360.0, 360.0)),
        "pitch": (_F, -22.0, (-89.9, 89.9)),
        "width": ("int", 640, (16, 4096)),
        "height": ("int", 480, (16, 4096)),
    },
}
_OPTIONAL_SECTIONS = {"obstacle"}
_SIZES = {"vec2": 2, "vec3": 3, "vec7": 7, "rgba": 4, "range": 2}


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Invalid(Exception):
    """One key's problem; load_scene adds the file name."""


def _check(where: str, kind: str, value, bounds):
    """Return the value converted to its kind; raise _Invalid saying what is wrong."""
    if kind == "str":
        if not isinstance(value, str):
            raise _Invalid(f"{where} must be a string")
        return value
    if kind == "choice":
        if value not in bounds:
            raise _Invalid(f"{where} must be one of {', '.join(repr(b) for b in bounds)}")
        return value
    if kind == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            raise _Invalid(f"{where} must be an integer")
        if not bounds[0] <= value <= bounds[1]:
            raise _Invalid(f"{where} = {value} is out of range [{bounds[0]}, {bounds[1]}]")
        return value
    if kind == _F:
        if not _number(value) or not math.isfinite(value):
            raise _Invalid(f"{where} must be a number")
        if not bounds[0] <= value <= bounds[1]:
            raise _Invalid(f"{where} = {value} is out of range [{bounds[0]:g}, {bounds[1]:g}]")
        return float(value)
    if kind == "strlist":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise _Invalid(f"{where} must be a list of strings")
        return [parse_disturbance(v) for v in value]
    n = _SIZES[kind]
    if not isinstance(value, list) or len(value) != n or not all(_number(v) for v in value):
        raise _Invalid(f"{where} must be a list of {n} numbers")
    out = [float(v) for v in value]
    for v in out:
        if not (math.isfinite(v) and bounds[0] <= v <= bounds[1]):
            raise _Invalid(f"{where} = {value} has a value out of range [{bounds[0]:g}, {bounds[1]:g}]")
    if kind == "range" and out[0] > out[1]:
        raise _Invalid(f"{where} = {value}: the low end is above the high end")
    return out


def _section(doc: dict, name: str) -> dict | None:
    node = doc
    for part in name.split(".") if name else []:
        node = node.get(part) if isinstance(node, dict) else None
        if node is None:
            return None
    return node


def _fail(path: str, message: str):
    raise BtufError(f"{os.path.basename(path)}: {message}")


def resolve_urdf(urdf: str, scene_dir: str) -> str | None:
    """A URDF path relative to the scene file, else inside pybullet_data."""
    import pybullet_data  # a path helper only; it does not import pybullet

    for base in (scene_dir, pybullet_data.getDataPath()):
        candidate = os.path.join(base, urdf)
        if os.path.isfile(candidate):
            return candidate
    return None


def _looks_like_urdf(path: str) -> bool:
    """Whether a file starts like a URDF robot description: PyBullet's loader would
    otherwise fail on it mid-reset with an untyped error."""
    try:
        head = read_input(path, "URDF file")[:64 * 1024]
    except BtufError:
        return False
    return b"<robot" in head


def load_scene(path: str, overrides: dict | None = None) -> SimpleNamespace:
    """Parse and validate ``path``; return sections as namespaces with defaults filled,
    and ``overrides`` put in (``apply_overrides``)."""
    if not os.path.lexists(path):
        _fail(path, "scene file not found")
    data = read_input(path, "scene file")  # a plain file only, of a bounded size
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except tomllib.TOMLDecodeError as exc:
        _fail(path, f"not valid TOML ({exc})")
    except UnicodeDecodeError:
        _fail(path, "not a text file (a scene is TOML)")
    except RecursionError:
        _fail(path, "not valid TOML (nested too deeply)")
    except ValueError:  # a whole number of more digits than int() converts
        _fail(path, "not valid TOML (a number of too many digits)")

    known_top = set(_SCHEMA[""]) | {s.split(".")[0] for s in _SCHEMA if s}
    for key in doc:
        if key not in known_top:
            _fail(path, f"unknown key {key!r} (known: {', '.join(sorted(known_top))})")

    scene = SimpleNamespace(path=os.path.abspath(path), obstacle=None)
    for section, keys in _SCHEMA.items():
        table = _section(doc, section)
        if table is None:
            if section in _OPTIONAL_SECTIONS:
                continue
            table = {}
        if not isinstance(table, dict):
            _fail(path, f"[{section}] must be a table")
        children = {s.split(".", 1)[1] for s in _SCHEMA if s.startswith(section + ".")} if section else set()
        values = {}
        for key, value in table.items():
            if section == "" and key in known_top - set(keys):
                continue
            if key in children:
                continue
            if key not in keys:
                where = f"[{section}] " if section else ""
                _fail(path, f"unknown key {where}{key!r} (known: {', '.join(keys)})")
        for key, (kind, default, bounds) in keys.items():
            where = f"{section}.{key}" if section else key
            if key not in table:
                if default is None:
                    _fail(path, f"missing required key {where!r}")
                values[key] = list(default) if isinstance(default, list) else default
                continue
            try:
                values[key] = _check(where, kind, table[key], bounds)
            except _Invalid as exc:
                _fail(path, str(exc))
        target = scene
        parts = section.split(".") if section else []
        for part in parts[:-1]:
            target = getattr(target, part)
        if parts:
            setattr(target, parts[-1], SimpleNamespace(**values))
        else:
            for key, value in values.items():
                setattr(scene, key, value)

    scene_dir = os.path.dirname(os.path.abspath(path))
    for section in ("plane", "robot", "table", "object"):
        urdf = getattr(scene, section).urdf
        resolved = resolve_urdf(urdf, scene_dir)
        if resolved is None:
            _fail(path, f"{section}.urdf = {urdf!r} not found next to the scene or in pybullet_data")
        if not _looks_like_urdf(resolved):
            _fail(path, f"{section}.urdf = {urdf!r} is not a URDF file (no <robot> element)")
        getattr(scene, section).urdf_path = resolved
    return apply_overrides(scene, overrides)


# --- what a run may vary (btuf run/sweep --vary, --grid) and disturb (--disturb) -----

#: Scene fields that ``--vary``/``--grid`` may set, as {path: (section, key, help)}; the
#: bounds are the schema's. ``object.position.x``/``.y`` replace the scene's random offset
#: of the cube from ``object.xy`` (so the other draws of the seed stay as they were).
VARIABLES: dict[str, tuple[str, str, str]] = {
    "object.mass": ("object", "mass", "the cube's mass, kg"),
    "object.friction": ("object", "friction", "the cube's lateral friction"),
    "object.position.x": ("object.randomize", "x", "the cube's x offset from object.xy, m"),
    "object.position.y": ("object.randomize", "y", "the cube's y offset from object.xy, m"),
    "object.yaw": ("object.randomize", "yaw", "the cube's yaw offset from object.yaw, rad"),
    "obstacle.probability": ("obstacle", "probability", "the chance that the obstacle is there"),
    "obstacle.mass": ("obstacle", "mass", "the obstacle's mass, kg"),
    "obstacle.friction": ("obstacle", "friction", "the obstacle's lateral friction"),
    "table.friction": ("table", "friction", "the table top's lateral friction"),
    "robot.grip_force": ("robot", "grip_force", "newtons per finger"),
    "physics.gravity": ("physics", "gravity", "m/s^2"),
}

#: The forms of a disturbance (``--disturb`` or the scene's ``disturb`` list). WHEN is a
#: simulated time in seconds (``2.5``) or the moment an action starts, optionally later
#: by some seconds (``LiftObjectFromTableWithArm+0.3``).
DISTURBANCES = (
    "obstacle.appear@WHEN (the scene's obstacle appears, if the seed draws one)",
    "object.impulse=IX,IY,IZ@WHEN (an impulse on the cube, N*s)",
    "object.slip=SECONDS@WHEN (the cube loses its friction for that long, so a held cube slides out of the fingers)",
    "object.move=X,Y,Z@WHEN / obstacle.move=X,Y,Z@WHEN (the operator puts a body there, m)",
)
_DISTURB_TARGETS = {"obstacle.appear": 0, "object.impulse": 3, "object.slip": 1, "object.move": 3, "obstacle.move": 3}


def bounds(path: str) -> tuple[float, float]:
    """The schema's (low, high) for a variable field."""
    section, key, _ = VARIABLES[path]
    return _SCHEMA[section][key][2]


def parse_disturbance(text: str) -> SimpleNamespace:
    """``what[=numbers]@when`` as (what, values, at time | None, after action | None, delay)."""
    import re

    forms = "; forms: " + "; ".join(DISTURBANCES)
    match = re.fullmatch(r"\s*([a-z.]+)(?:=([^@]*))?@\s*([A-Za-z_][A-Za-z0-9_]*)?\s*(?:\+?\s*([0-9.eE+-]+))?\s*",
                         text)
    if not match or match.group(1) not in _DISTURB_TARGETS:
        raise _Invalid(f"disturbance {text!r} is not understood{forms}")
    what, raw, action, number = match.groups()
    count = _DISTURB_TARGETS[what]
    try:
        values = [float(v) for v in raw.split(",")] if raw else []
        when = float(number) if number else 0.0
    except ValueError:
        raise _Invalid(f"disturbance {text!r}: numbers expected{forms}") from None
    if len(values) != count or not all(math.isfinite(v) and abs(v) <= 5.0 for v in values):
        raise _Invalid(f"disturbance {text!r}: {what} takes {count or 'no'} value(s)"
                       f"{' (each within 5)' if count else ''}{forms}")
    if what == "object.slip" and values[0] <= 0.0:
        raise _Invalid(f"disturbance {text!r}: object.slip takes a duration above 0 s{forms}")
    if action is None and number is None:
        raise _Invalid(f"disturbance {text!r}: say when, after @ (seconds, or an action's name){forms}")
    if not (math.isfinite(when) and 0.0 <= when <= 3600.0):
        raise _Invalid(f"disturbance {text!r}: the time must be between 0 and 3600 s")
    return SimpleNamespace(what=what, values=values, at=None if action else when, action=action,
                           delay=when if action else 0.0, text=text.strip())


def apply_overrides(scene: SimpleNamespace, overrides: dict | None) -> SimpleNamespace:
    """The scene with ``overrides`` ({variable path: number, "disturb": [text, ...]}) put in;
    BtufError naming the valid paths for anything else. Changes ``scene`` in place."""
    name = os.path.basename(scene.path)
    for path, value in (overrides or {}).items():
        if path == "disturb":
            try:
                scene.disturb = list(scene.disturb) + [parse_disturbance(t) for t in value]
            except _Invalid as exc:
                _fail(scene.path, str(exc))
            continue
        if path not in VARIABLES:
            raise BtufError(f"{name}: {path!r} cannot be varied; variable fields: {', '.join(VARIABLES)}")
        section, key, _ = VARIABLES[path]
        low, high = bounds(path)
        if not _number(value) or not (math.isfinite(value) and low <= value <= high):
            raise BtufError(f"{name}: {path} = {value!r} is out of range [{low:g}, {high:g}]")
        table = scene
        for part in section.split("."):
            table = getattr(table, part, None)
            if table is None:
                raise BtufError(f"{name}: {path}: the scene has no [{section.split('.')[0]}]")
        setattr(table, key, [float(value)] * 2 if _SCHEMA[section][key][0] == "range" else float(value))
    return scene
