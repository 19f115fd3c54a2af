"""The `teach` command: fit a movement primitive to demonstrations and write a learned-skill
file, which btuf then registers from the skill folders like any other skill.

numpy and movement_primitives are imported only once every input has been checked.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import List, Optional

import typer

from btuf_cli.commands.base import command, state, tell
from btuf_cli.errors import BtufError


def _clash(name: str, output: Path) -> None:
    """A learned skill may not take the name of an installed skill, nor of another learned file."""
    from btuf_cli.plugins.learned import PLUGIN, loaded
    from btuf_cli.plugins.registry import registry_cached

    registry = registry_cached(state["no_plugins"])
    others = sorted({e.plugin for e in registry.entries["skills"].get(name, []) if e.plugin != PLUGIN})
    if others:
        raise BtufError(f"the skill {name!r} is installed already (plugin {', '.join(others)}); choose another name")
    if name in registry.entries["conditions"]:
        raise BtufError(f"{name!r} is the name of a condition; choose another name for the skill")
    for path, doc in loaded()[0]:
        if doc["name"] == name and os.path.realpath(path) != os.path.realpath(output):
            raise BtufError(f"the skill {name!r} is learned already in {path} (write over it with -o {path})")


@command("teach")
def teach_cmd(
    name: str = typer.Argument(..., help="The new skill's name (letters, digits and _)."),
    demos: List[Path] = typer.Argument(..., help="Demonstration files (JSON Lines; see the README).", metavar="DEMO…"),
    frame: str = typer.Option("object", "--frame", help="object: start and goal follow the body's pose at run "
                              "time; world: the motion is replayed where it was shown."),
    body: str = typer.Option("object", "--body", help="The body --frame object follows (object or obstacle)."),
    requires: Optional[List[str]] = typer.Option(None, "--requires", help="A fact the skill needs (repeatable; !F: not F)."),
    achieves: Optional[List[str]] = typer.Option(None, "--achieves", help="A fact the skill makes hold (repeatable)."),
    violates: Optional[List[str]] = typer.Option(None, "--violates", help="A fact the skill may undo (repeatable)."),
    output: Optional[Path] = typer.Option(None, "--output", "-o", help="The learned-skill file (default: skills/NAME.toml)."),
):
    """Teach a skill by demonstration: fit a Cartesian DMP (the hand's pose) and the gripper's
    events to the demonstrations, and write a learned-skill file; prints its path."""
    from btuf_cli.document import outputs, store
    from btuf_cli.learning import demo, frames, skillfile

    if not skillfile.NAME.match(name):
        raise BtufError(f"{name!r} is not a valid skill name (letters, digits and _)")
    if frame not in frames.FRAMES:
        raise BtufError(f"--frame {frame!r}: unknown frame (use {' or '.join(frames.FRAMES)})")
    if body not in ("object", "obstacle"):
        raise BtufError(f"--body {body!r}: unknown body (use object or obstacle)")
    facts = {"requires": requires or [], "achieves": achieves or [], "violates": violates or []}
    for key, values in facts.items():
        for fact in values:
            if not skillfile.FACT.match(fact):
                raise BtufError(f"--{key} {fact!r}: not a fact name (Name, or !Name for its negation)")
    output = output or Path("skills") / f"{name}{skillfile.SUFFIX}"
    if output.suffix != skillfile.SUFFIX:
        raise BtufError(f"-o {output}: a learned-skill file ends in {skillfile.SUFFIX}")
    outputs.refuse(output, "the learned skill", [(path, "the demonstration") for path in demos],
                   own=outputs.SKILL, owns=lambda path: outputs.skill_name(path) == name)
    _clash(name, output)
    read = [demo.read(path) for path in demos]
    from btuf_cli.learning.teach import fit

    doc = fit(name, read, frame, body, **facts)
    text = skillfile.dumps(doc)
    output.parent.mkdir(parents=True, exist_ok=True)
    with store.locked(output):
        store.write_atomic(output, text)
    tell(f"taught {name} from {len(read)} demonstration(s), frame {frame}: {doc['primitive']['execution_time']:g} s")
    print(output)
