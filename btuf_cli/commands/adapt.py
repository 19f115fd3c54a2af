"""The commands that adapt a tree without starting over (registered on btuf's app):
``move``, ``set``, ``replace`` and ``redo``. Each is one edit through the write protocol
(``cli._edit``, or ``cli.step_back`` for redo): locked, atomic, one history entry,
undoable byte for byte; they read the cached registry, as the other edits do."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from btuf_cli.document import adapt
from btuf_cli.document import history
from btuf_cli.commands.base import AtOpt, ParamOpt, RenderOpt, TreeArg, checked_leaf, complete, edit, parse_params, state
from btuf_cli.commands.base import command, step_back
from btuf_cli.errors import BtufError

TargetArg = typer.Argument(..., help="Id (or unique name) of the node.", metavar="TARGET")


@command("move")
def move(
    ctx: typer.Context,
    tree: Path = TreeArg,
    target: str = TargetArg,
    at: Optional[int] = typer.Option(None, "--at", help="0-based position in the list, counted without the node."),
    into: Optional[str] = typer.Option(None, "--in", help="Move it inside this node, where an add --in would put it."),
    render: Optional[Path] = RenderOpt,
):
    """Move a node, or a whole branch, to another position or parent; its ids stay."""
    edit(ctx, tree, lambda t: adapt.move(t, target, at, into), render)


@command("set")
def set_cmd(
    ctx: typer.Context,
    tree: Path = TreeArg,
    target: str = typer.Argument(..., help="Id (or unique name) of the node, or `tree` for the tree itself.",
                                 metavar="TARGET"),
    assignments: Optional[List[str]] = typer.Argument(
        None, help="A parameter (of an action or condition) or a setting, typed as --param is.", metavar="KEY=VALUE..."
    ),
    unset: Optional[List[str]] = typer.Option(None, "--unset", help="Return this parameter or setting to its default."),
    label: Optional[str] = typer.Option(None, "--label", help="A control node's label."),
    memory: Optional[bool] = typer.Option(
        None, "--memory/--reactive", help="A sequence's or fallback's memory: keep progress, or re-tick from the first."
    ),
    policy: Optional[str] = typer.Option(None, "--policy", help="A parallel's policy: all, one, or a threshold M."),
    count: Optional[int] = typer.Option(None, "--count", help="A repeat's or retry's count."),
    duration: Optional[float] = typer.Option(None, "--duration", help="A timeout's duration (simulated seconds)."),
    render: Optional[Path] = RenderOpt,
):
    """Change a node's parameters (checked against its skill) or settings, or the tree's own
    (target `tree`: name=…, require-goal=true|false; also `btuf set TREE require-goal true`)."""
    from btuf_cli.document.params import SETTING, split
    from btuf_cli.document.settings import SETTINGS

    if assignments and len(assignments) == 1 and "=" not in assignments[0]:
        if target not in SETTINGS:
            raise BtufError(f"set {target} {assignments[0]}: expected key=value, or a setting of the tree "
                            f"({', '.join(SETTINGS)}) and true or false")
        target, assignments = "tree", [f"{target}={assignments[0]}"]  # `btuf set TREE require-goal true`
    pairs = split(assignments, "set", SETTING)
    keys = list(unset or [])
    for key in keys:
        if keys.count(key) > 1:
            raise BtufError(f"--unset {key!r} given twice")
    flags = {"label": label, "memory": memory, "policy": policy, "count": count, "duration": duration}
    edit(ctx, tree, lambda t: adapt.configure(t, target, pairs, keys, flags, _declared), render)


@command("replace")
def replace_cmd(
    ctx: typer.Context,
    tree: Path = TreeArg,
    target: str = typer.Argument(..., help="Id (or unique name) of an action or condition.", metavar="TARGET"),
    skill: str = typer.Argument(..., help="The skill (or condition) it runs from now on.", metavar="SKILL",
                                autocompletion=complete("skills")),
    param: Optional[List[str]] = ParamOpt,
    render: Optional[Path] = RenderOpt,
):
    """Swap the skill of an action (or the condition of a check) in place: same id, same position."""
    params = parse_params(param)
    edit(ctx, tree, lambda t: adapt.replace_leaf(t, target, skill, params, checked_leaf), render)


@command("redo")
def redo(
    ctx: typer.Context,
    tree: Path = TreeArg,
    force: bool = typer.Option(False, "--force", help="Redo even if the file was changed outside btuf."),
    render: Optional[Path] = RenderOpt,
):
    """Redo what the last undo undid, byte for byte (repeatable, until the next edit)."""
    step_back(ctx, tree, force, render, history.redo, "redone")


def _declared(node, params: dict, unset: tuple) -> dict:
    """A leaf's parameters checked and typed against what its skill declares; a key to
    unset must be declared or set (so a stale one can always be removed)."""
    from btuf_cli.plugins.registry import registry_cached, warn_broken

    registry = registry_cached(state["no_plugins"])
    warn_broken(registry)
    entry = registry.find("skills" if node.kind == "action" else "conditions", node.name, node.plugin)
    names = [p["name"] for p in entry.params]
    for key in unset:
        if key not in names and key not in node.params:
            raise BtufError(f"{entry.name} has no parameter {key!r} (its parameters: {', '.join(names) or 'none'})")
    return registry.check_params(entry, params)
