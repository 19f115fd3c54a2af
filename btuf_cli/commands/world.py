"""The `world` commands (a sub-app on btuf's app): make, show, change and picture a world file.

A world file (``btuf_cli/world.py``) is the simulated world that ``btuf run --world``
continues across runs. ``show`` reads only the file; ``new``, ``set`` and ``snapshot``
start the simulator, so they import it inside the command.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import List, Optional

import typer

from btuf_cli.commands.base import SCENE_OPTION, SEED_OPTION, command, command_group, state
from btuf_cli.errors import BtufError
from btuf_cli.text import json_text, printable, say

world_app = command_group("world", "World files: the simulated world that `btuf run --world FILE` continues across runs.")

FILE = typer.Argument(..., help="The world file (JSON, written by btuf).", metavar="FILE")


def _simulator(name: str, pictures: bool = False):
    from btuf_cli.running.episodes import make_world, release
    from btuf_cli.plugins.registry import load_registry, warn_broken
    from btuf_cli.running.world import require

    registry = load_registry(state["no_plugins"])
    warn_broken(registry)
    sim = make_world(registry, name, False, pictures=pictures)
    try:
        require(sim, name)
    except BaseException:
        release(sim)
        raise
    return registry, sim


def _opened(path: Path, pictures: bool = False):
    """(doc, sim, scene path): the world a file holds, restored in a started simulator."""
    from btuf_cli.running import world as worlds
    from btuf_cli.running.episodes import release, resolve_scene

    doc = worlds.read(path)
    if doc is None:
        raise BtufError(f"{path}: no such world file (make one with `btuf world new {path} --scene S`)")
    registry, sim = _simulator(doc["simulator"], pictures)
    try:
        name, scene_path = resolve_scene(registry, doc["simulator"], doc["scene"])
        worlds.fits(doc, str(path), doc["simulator"], name, scene_path)
        worlds.restore(sim, doc, scene_path, str(path), state["no_plugins"])
    except BaseException:
        release(sim)
        raise
    return doc, sim, scene_path


@command("new", on=world_app)
def new_cmd(
    path: Path = FILE,
    scene: Optional[str] = SCENE_OPTION,
    seed: int = SEED_OPTION,
    simulator: str = typer.Option("pybullet", "--simulator", help="The simulator whose world it is."),
):
    """Make a world file: the scene as a run starts in it, before any run."""
    from btuf_cli.document import outputs, store
    from btuf_cli.running import world as worlds
    from btuf_cli.running.episodes import release, resolve_scene

    outputs.refuse(path, "the world", outputs.scene_file(scene), own=outputs.WORLD)
    real = store.target(path)
    with store.locked(real):
        if path.exists():  # a link that points nowhere: the world is made where it points
            raise BtufError(f"{path}: exists already; remove it first, or continue it with `btuf run TREE --world {path}`")
        registry, sim = _simulator(simulator)
        try:
            name, scene_path = resolve_scene(registry, simulator, scene)
            worlds.start(sim, scene_path, seed)
            doc = worlds.capture(sim, simulator, name, scene_path, seed, 0)
        finally:
            release(sim)
        worlds.write(path, doc)
    say(f"btuf: made {path}: a {simulator} world of scene {name} (seed {seed})")


@command("show", on=world_app)
def show_cmd(
    path: Path = FILE,
    as_json: bool = typer.Option(False, "--json", help="One JSON object instead of text."),
):
    """Print what a world file holds: the bodies' poses, what moved, the blackboard."""
    from btuf_cli.running import world as worlds

    doc = worlds.read(path)
    if doc is None:
        raise BtufError(f"{path}: no such world file (make one with `btuf world new {path} --scene S`)")
    view = summary(doc, str(path))
    if as_json:
        print(json_text(view, ensure_ascii=False, sort_keys=True))
        return
    print("\n".join(printable(line) for line in describe(view)))


def summary(doc: dict, where: str) -> dict:
    """What `world show` reports: the file's origin and clock, the simulator's bodies and facts, the blackboard."""
    state = doc["state"]
    out = {"file": where, "simulator": doc["simulator"], "scene": doc["scene"], "seed": doc["seed"],
           "runs": doc["runs"], "time": doc["time"], "bodies": state.get("bodies", {}),
           "blackboard": doc["blackboard"]}
    if "facts" in state:
        out["facts"] = state["facts"]
    return out


def _xyz(values) -> str:
    return " ".join(f"{v:.4f}" for v in values)


def describe(view: dict) -> list[str]:
    runs = view["runs"]
    lines = [f"{view['file']}: a {view['simulator']} world of scene {view['scene']} (seed {view['seed']}); "
             f"{runs} run{'' if runs == 1 else 's'}, {view['time']:.2f} s simulated"]
    for name, body in view["bodies"].items():
        if body.get("removed"):
            lines.append(f"  {name:<9} removed")
        elif "position" in body:
            moved = body.get("moved", 0.0)
            note = f"moved {moved * 100:.1f} cm since the scene's start" if moved >= 0.001 else "where the scene put it"
            lines.append(f"  {name:<9} at {_xyz(body['position'])}  {note}")
        elif "joints" in body:
            lines.append(f"  {name:<9} joints {_xyz(body['joints'])}")
            if "gripper" in body:
                lines.append(f"  {'':<9} gripper at {_xyz(body['gripper'])}, fingers {_xyz(body.get('fingers', []))}")
    for fact, holds in view.get("facts", {}).items():
        lines.append(f"  fact {fact}: {'holds' if holds else 'does not hold'}")
    lines.append("blackboard" + ("" if view["blackboard"] else ": empty"))
    for key, value in view["blackboard"].items():
        lines.append(f"  {key} = {json.dumps(value)}")
    return lines


@command("set", on=world_app)
def set_cmd(
    path: Path = FILE,
    settings: List[str] = typer.Argument(
        ..., help="Changes, in order: object.position=X,Y,Z, obstacle.position=X,Y,Z, obstacle.remove "
                  "(PyBullet); fact.NAME=true|false (null world).", metavar="SETTING...",
    ),
):
    """Change the world between runs, as the operator in the thesis's experiment did."""
    from btuf_cli.document import store
    from btuf_cli.running import world as worlds
    from btuf_cli.running.episodes import release

    with store.locked(store.target(path)):
        worlds.refuse_read_only(path)
        doc, sim, scene_path = _opened(path)
        try:
            change = getattr(sim, "change", None)
            if not callable(change):
                raise BtufError(f"simulator {doc['simulator']!r} offers no changes to its world")
            for setting in settings:
                key, sep, value = setting.partition("=")
                change(key, value if sep else None)
            new = worlds.capture(sim, doc["simulator"], doc["scene"], scene_path, doc["seed"], doc["runs"])
        finally:
            release(sim)
        worlds.write(path, new)
    say(f"btuf: changed {path}: {', '.join(settings)}")


@command("snapshot", on=world_app)
def snapshot_cmd(
    path: Path = FILE,
    output: Path = typer.Option(..., "-o", "--output", help="The PNG file to write.", metavar="PNG"),
):
    """Write a picture of the world a file holds (PNG, from the scene's camera)."""
    from btuf_cli.document import outputs, store
    from btuf_cli.running.episodes import release

    outputs.refuse(output, "the picture", [(path, "the world file")])
    doc, sim, _ = _opened(path, pictures=True)
    try:
        take = getattr(sim, "snapshot", None)
        if take is None:
            raise BtufError(f"simulator {doc['simulator']!r} cannot take pictures")
        tmp = store.prepare(output, b"")
        try:
            take(tmp)
            store.install(tmp, output)
        except BaseException:
            store.discard(tmp)
            raise
    finally:
        release(sim)
