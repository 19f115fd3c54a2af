"""World files: one simulated world kept across runs (``btuf run --world``, ``btuf world``).

In the thesis's loop the simulation keeps running between execution runs: the tree
fails, the operator adapts it, and the next run continues where the last one left the
world. A world file holds that world between btuf commands: which simulator, scene
(and the scene file's fingerprint) and seed it came from, the simulator's own saved
state (``save()``/``restore()``, optional in the simulator interface), the blackboard,
and a checksum. It is JSON, written like tree files (a temporary file renamed over
it, under the file's lock), with no history: the tree's history records the runs.

Only the standard library is imported here; py_trees only inside the functions that
move the blackboard, which run next to a simulator anyway.
"""

from __future__ import annotations

import hashlib
import json
import math
import traceback
from pathlib import Path

from btuf_cli.document import store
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


def _checksum(doc: dict) -> str:
    body = {k: v for k, v in doc.items() if k != "checksum"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def encode(doc: dict) -> str:
    """The world file's text: canonical JSON (the same world, the same bytes) with a checksum."""
    doc = {MAGIC: FORMAT, **{k: doc[k] for k in KEYS}}
    doc["checksum"] = _checksum(doc)
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n"


def decode(text: str, where: str) -> dict:
    """Parse and check a world file's text; every problem is one BtufError line."""
    try:
        doc = json.loads(text)
    except ValueError:
        doc = None
    if not isinstance(doc, dict) or MAGIC not in doc:
        raise BtufError(f"{where}: not a btuf world file (truncated, or another file; make one with "
                        f"`btuf world new {where} --scene S`)")
    if doc[MAGIC] != FORMAT:
        raise BtufError(f"{where}: world file format {doc[MAGIC]!r}; this btuf reads format {FORMAT}")
    missing = [k for k in (*KEYS, "checksum") if k not in doc]
    if missing:
        raise BtufError(f"{where}: the world file has no {missing[0]!r}")
    if doc["checksum"] != _checksum(doc):
        raise BtufError(f"{where}: the world file is damaged (its checksum does not match; was it edited?)")
    if not isinstance(doc["simulator"], str) or not isinstance(doc["state"], dict) or not isinstance(
            doc["blackboard"], dict):
        raise BtufError(f"{where}: the world file's simulator, state or blackboard has the wrong type")
    return doc


def read(path: Path) -> dict | None:
    """The world a file holds, or None when there is no such file (a new world)."""
    if not (path.exists() or path.is_symlink()):
        return None
    return decode(store.read_text(path, "world"), str(path))


def write(path: Path, doc: dict) -> None:
    """Replace the world file atomically (the caller holds its lock)."""
    store.write_atomic(store.target(path), encode(doc))


def supports(sim) -> bool:
    return callable(getattr(sim, "save", None)) and callable(getattr(sim, "restore", None))


def require(sim, simulator: str) -> None:
    if not supports(sim):
        raise BtufError(f"simulator {simulator!r} cannot save and restore its world (no save/restore); "
                        "run without --world")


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


def restore(sim, doc: dict, scene_path: str | None, where: str) -> None:
    """Put ``sim`` and the blackboard in the world ``doc`` holds (after a cleared blackboard)."""
    from py_trees.blackboard import Blackboard

    from btuf_cli.errors import SimulatorError

    Blackboard.clear()
    try:
        sim.restore(scene_path, doc["seed"], doc["state"])
    except BtufError as exc:
        if exc.code == 2:
            raise BtufError(f"{where}: {exc}") from None
        raise
    except Exception as exc:  # noqa: BLE001
        raise SimulatorError(f"the simulator failed in restore(): {type(exc).__name__}: {exc}",
                             traceback.format_exc()) from None
    for key, value in doc["blackboard"].items():
        Blackboard.set(key, value)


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
