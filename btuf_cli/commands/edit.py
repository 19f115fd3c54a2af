"""Commands that create and adapt a tree: new, add-action, add-condition, add-node,
chain, remove, attach, undo. Each is a pure edit (document/edits.py) put through the
write protocol by ``base.edit``."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import List, Optional

import typer

from btuf_cli.commands.base import (
    AtOpt, InOpt, ParamOpt, RenderOpt, TreeArg, checked_leaf, check_render_target, command, complete, create, edit,
    maybe_render, parse_params, step_back, tell,
)
from btuf_cli.document import edits, history, store
from btuf_cli.errors import BtufError


@command("new")
def new(
    ctx: typer.Context,
    tree: Path = TreeArg,
    name: Optional[str] = typer.Option(None, "--name", help="The tree's name (default: the file's stem)."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing file."),
    free: bool = typer.Option(False, "--free", help="Start with an empty root instead of the guided structure."),
    root: str = typer.Option("sequence", "--root", help="Kind of the free tree's root: sequence, fallback, parallel."),
    from_tree: Optional[Path] = typer.Option(None, "--from", help="Start as a copy of this saved tree (the thesis's load)."),
    render: Optional[Path] = RenderOpt,
):
    """Create a tree: the guided base structure (R0, S0, F0, S1, I1, I0), a free one, or a copy."""
    name = name or tree.stem
    from btuf_cli.document.model import check_text

    check_text(name, "--name")
    if from_tree is not None:
        if free:
            raise BtufError("--from copies a tree as it is; it cannot be combined with --free")
        new_tree = dataclasses.replace(store.load(from_tree), name=name)
    elif free:
        if root not in ("sequence", "fallback", "parallel"):
            raise BtufError(f"--root must be sequence, fallback or parallel, not {root!r}")
        new_tree = edits.new_free(name, root)
    else:
        new_tree = edits.new_guided(name)
    copied = [(from_tree, "the copied tree")] if from_tree is not None else []
    check_render_target(render, tree, *copied)
    create(ctx, tree, store.dumps(new_tree), force, str(from_tree) if from_tree else None, copied)
    tell(f"{tree}: new {new_tree.structure} tree {name!r}" + (f" copied from {from_tree}" if from_tree else ""))
    maybe_render(new_tree, render)


@command("add-action")
def add_action(
    ctx: typer.Context,
    tree: Path = TreeArg,
    skill: str = typer.Argument(..., help="Skill name (plugin:Name picks a plugin).", metavar="SKILL", autocompletion=complete("skills")),
    at: Optional[int] = AtOpt,
    into: Optional[str] = InOpt,
    param: Optional[List[str]] = ParamOpt,
    render: Optional[Path] = RenderOpt,
):
    """Add an action (a robot skill) to the action list S1, or --in a branch or node."""
    name, params = checked_leaf("action", skill, parse_params(param))
    edit(ctx, tree, lambda t: edits.add_leaf(t, "action", name, params, at, into), render)


@command("add-condition")
def add_condition(
    ctx: typer.Context,
    tree: Path = TreeArg,
    condition: str = typer.Argument(..., help="Condition name (a trailing ? is fine).", metavar="CONDITION", autocompletion=complete("conditions")),
    at: Optional[int] = AtOpt,
    into: Optional[str] = InOpt,
    param: Optional[List[str]] = ParamOpt,
    render: Optional[Path] = RenderOpt,
):
    """Add a condition (goal check) to F0 before the actions, or --in a branch or node."""
    name, params = checked_leaf("condition", condition, parse_params(param))
    edit(ctx, tree, lambda t: edits.add_leaf(t, "condition", name, params, at, into), render)


@command("add-node")
def add_node(
    ctx: typer.Context,
    tree: Path = TreeArg,
    kind: str = typer.Argument(..., help="sequence, fallback, parallel, or a decorator (inverter, retry, …).", metavar="KIND"),
    into: Optional[str] = InOpt,
    at: Optional[int] = AtOpt,
    label: Optional[str] = typer.Option(None, "--label", help="A label shown instead of the kind."),
    memory: Optional[bool] = typer.Option(
        None, "--memory/--reactive", help="Keep progress between ticks, or re-tick from the first child."
    ),
    policy: Optional[str] = typer.Option(None, "--policy", help="Parallel: all, one, or a threshold M."),
    count: Optional[int] = typer.Option(None, "--count", help="repeat/retry: how many times."),
    duration: Optional[float] = typer.Option(None, "--duration", help="timeout: simulated seconds."),
    render: Optional[Path] = RenderOpt,
):
    """Add a control node anywhere: sequence, fallback, parallel or a decorator."""
    options = {k: v for k, v in (("count", count), ("duration", duration)) if v is not None}
    edit(ctx, tree, lambda t: edits.add_node(t, kind, into, at, label, memory, policy, options), render)


@command("chain")
def chain(
    ctx: typer.Context,
    tree: Path = TreeArg,
    condition: str = typer.Option(..., "--condition", "-c", help="The check the branch achieves.", autocompletion=complete("conditions")),
    action: List[str] = typer.Option(..., "--action", "-a", help="An action that achieves it (repeatable, in order).", autocompletion=complete("skills")),
    replace: Optional[str] = typer.Option(None, "--replace", help="Put the branch in place of this action or branch."),
    at: Optional[int] = AtOpt,
    into: Optional[str] = InOpt,
    render: Optional[Path] = RenderOpt,
):
    """Backward chaining: add fallback[CONDITION?, sequence[ACTION…]]; prints the branch id, then its children's."""
    cond, _ = checked_leaf("condition", condition, {})
    actions = [checked_leaf("action", a, {}) for a in action]
    edit(ctx, tree, lambda t: edits.chain(t, cond, actions, replace, at, into), render)


@command("remove")
def remove(
    ctx: typer.Context,
    tree: Path = TreeArg,
    target: str = typer.Argument(..., help="Id (or unique name) of a condition, action or branch.", metavar="TARGET"),
    render: Optional[Path] = RenderOpt,
):
    """Remove a condition, an action, or a chained or attached branch in full."""
    edit(ctx, tree, lambda t: edits.remove(t, target), render)


@command("attach")
def attach(
    ctx: typer.Context,
    tree: Path = TreeArg,
    other: Path = typer.Argument(..., help="A saved tree whose behaviour becomes an alternative branch.", metavar="OTHER"),
    name: Optional[str] = typer.Option(None, "--name", help="The branch's name (default: OTHER's name)."),
    at: Optional[int] = typer.Option(None, "--at", help="Position among the alternatives (0 = first)."),
    into: Optional[str] = InOpt,
    render: Optional[Path] = RenderOpt,
):
    """Attach a copy of another tree's behaviour as an alternative, before the reset Idler."""
    if other.resolve() == tree.resolve():
        raise BtufError(f"cannot attach {tree} into itself")
    other_tree = store.load(other)
    edit(ctx, tree, lambda t: edits.attach(t, other_tree, name or other_tree.name, str(other), into, at), render,
         inputs=((other, "the attached tree"),))


@command("undo")
def undo(
    ctx: typer.Context,
    tree: Path = TreeArg,
    force: bool = typer.Option(False, "--force", help="Undo even if the file was changed outside btuf."),
    render: Optional[Path] = RenderOpt,
):
    """Revert the last edit (repeatable, back to the tree's creation); the file is restored byte for byte."""
    step_back(ctx, tree, force, render, history.undo, "undone")
