"""The command line: parse, call pure functions, print, exit. Nothing else lives here.

stdout carries only what a script captures (ids, JSON, DOT); people get stderr.
Heavy modules (py_trees, pybullet, numpy, graphviz) are imported inside the
commands that need them, never at module level.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import sys
from pathlib import Path
from typing import List, Optional

import typer

from . import __version__, cache, edits, history, store
from .errors import BAD_INPUT, BtufError

app = typer.Typer(
    name="btuf",
    help="Build and adapt robot behaviour trees step by step (Behaviour Tree Update Framework).",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

_state = {"no_plugins": None, "debug": False}


def _version(value: bool):
    if value:
        print(f"btuf {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
    no_plugins: bool = typer.Option(
        False, "--no-plugins", help="Load no third-party plugins (also BTUF_NO_PLUGINS=1); built-ins stay."
    ),
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks of internal errors and failing skills."),
):
    """btuf: build and adapt robot behaviour trees step by step."""
    if no_plugins:
        _state["no_plugins"] = True
    _state["debug"] = debug or bool(os.environ.get("BTUF_DEBUG"))


def command(name: str, **kwargs):
    """Register a command whose BtufError becomes one line on stderr and its exit code."""

    def wrap(fn):
        @functools.wraps(fn)
        def run(*args, **kw):
            try:
                return fn(*args, **kw)
            except BtufError as exc:
                error(str(exc))
                raise typer.Exit(exc.code) from None

        return app.command(name, **kwargs)(run)

    return wrap


def error(message: str) -> None:
    """One line on stderr; what the user gave is shown with control characters escaped."""
    from .view import printable

    print(f"btuf: error: {printable(message)}", file=sys.stderr)


def print_json(data, **options) -> None:
    import json  # only the --json commands need it

    text = json.dumps(data, **options)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:  # a file name that is not UTF-8: escaped, still valid JSON
        text = json.dumps(data, **{**options, "ensure_ascii": True})
    print(text)


def tell(message: str) -> None:
    """Human feedback: stderr, and only when someone is looking."""
    if sys.stderr.isatty():
        print(message, file=sys.stderr)


# --- shared options ---------------------------------------------------------

TreeArg = typer.Argument(..., help="The tree file (TOML).", metavar="TREE")


def _complete(kind: str):
    def complete(incomplete: str):
        from .plugins import registry_cached

        try:
            names = registry_cached(_state["no_plugins"]).names(kind)
        except Exception:
            return []
        bare = incomplete.rstrip("?")
        return [n for n in names if n.startswith(bare)]

    return complete


RenderOpt = typer.Option(None, "--render", help="Re-render the tree to this picture after the edit (or BTUF_RENDER).")
AtOpt = typer.Option(None, "--at", help="0-based position in the list (default: append).")
InOpt = typer.Option(None, "--in", help="Add inside this node (id) instead of the guided list.")
ParamOpt = typer.Option(None, "--param", "-p", help="key=value, repeatable; stored typed.")


def _invocation(ctx: typer.Context) -> str:
    """The command line as the user gave it, canonically spelt, so that `btuf log` replays
    it exactly: every argument, and every option that was given (0 and false included),
    but no default the user did not type, and no --render (a picture, not the tree)."""
    import shlex

    from typer._click.core import ParameterSource

    words = [ctx.command_path]
    for param in ctx.command.params:
        value = ctx.params.get(param.name)
        if param.name == "render" or value is None:
            continue
        if getattr(param, "param_type_name", "") == "argument":
            words += [shlex.quote(str(item)) for item in (value if isinstance(value, (list, tuple)) else [value])]
            continue
        if ctx.get_parameter_source(param.name) in (ParameterSource.DEFAULT, ParameterSource.DEFAULT_MAP):
            continue
        flag = param.opts[0]
        if isinstance(value, bool) and getattr(param, "is_flag", False):
            if not value and not param.secondary_opts:
                continue  # a plain flag set to false is no flag at all
            words.append(flag if value else param.secondary_opts[0])
        elif isinstance(value, (list, tuple)):
            for item in value:
                words += [flag, shlex.quote(str(item))]
        else:
            words += [flag, shlex.quote(str(value))]
    return " ".join(words)


def _edit(ctx: typer.Context, path: Path, change, render: Optional[Path]) -> None:
    """Load, change, record and atomically replace a tree under its lock; print new ids
    (the write protocol is transaction.py's)."""
    from .transaction import changing

    _check_render_target(render, path)
    with changing(path) as tx:
        before = tx.read()
        tree = store.loads(before, str(path))
        tree = dataclasses.replace(tree, spent=history.spent(tx.entries))  # ids are never reused
        new_tree, created = change(tree)
        after, doc = store.serialize(new_tree)
        moved_on = {k: n for k, n in new_tree.counters.items() if n > tree.counters.get(k, 0)}
        entry = history.edit_entry(_invocation(ctx), created, before, after, moved_on)
        tx.commit(after, entry, before, deliver=lambda: _deliver(created))
    cache.keep_parsed_tree(after, doc)  # so the next command on a large tree skips parsing
    tell(f"{path}: {ctx.info_name} done" + (f" ({', '.join(created)})" if created else ""))
    _maybe_render(new_tree, render)


def _deliver(created: list[str]) -> None:
    """Print the new ids and make sure they left (before the tree is replaced): an edit
    whose ids a script cannot read did not happen, so the script may safely retry it."""
    try:
        if created:
            sys.stdout.write("".join(f"{node_id}\n" for node_id in created))
        sys.stdout.flush()
    except OSError as exc:
        raise BtufError(f"cannot write the new ids to stdout ({exc.strerror or exc}); the edit was not made") from None


def _check_render_target(render: Optional[Path], tree: Path) -> None:
    target = render or os.environ.get("BTUF_RENDER")
    if target:
        store.refuse_overwrite(Path(target), tree, "the picture")


def _maybe_render(tree, render: Optional[Path]) -> None:
    target = render or os.environ.get("BTUF_RENDER")
    if not target:
        return
    from .render import render_to_file

    try:
        render_to_file(tree, Path(target))
    except BtufError as exc:  # the edit itself is saved; say so rather than fail it
        print(f"btuf: warning: the edit was saved, but the picture was not drawn: {exc}", file=sys.stderr)


def _checked_leaf(kind: str, text: str, params: dict) -> tuple[str, dict]:
    """Validate a leaf's name and parameters against the installed plugins."""
    from .model import split_name
    from .plugins import registry_cached, warn_broken

    plugin, name = split_name(text, kind)
    registry = registry_cached(_state["no_plugins"])
    warn_broken(registry)
    entry = registry.find("skills" if kind == "action" else "conditions", name, plugin)
    return text.rstrip("?"), registry.check_params(entry, params)


def _parse_params(pairs):
    from .params import parse

    return parse(pairs)


# --- creating ---------------------------------------------------------------


def create(ctx: typer.Context, tree: Path, text: str, force: bool, copied_from: Optional[str] = None) -> None:
    """Write a new tree and start its history (``new``, ``import``): one ``new`` entry,
    noting where a copy came from; with ``force`` an existing tree is replaced."""
    from .transaction import changing

    with changing(tree) as tx:
        if tx.exists() and not force:
            raise BtufError(f"{tree} already exists (use --force to overwrite it)")
        if tx.path.is_dir():
            raise BtufError(f"{tree} is a folder")
        current = tx.read() if tx.exists() else None
        entry = {"op": "new", "command": _invocation(ctx)}
        if copied_from:
            entry["from"] = copied_from
        tx.commit(text, entry, current)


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
    from .model import check_text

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
    _check_render_target(render, tree)
    create(ctx, tree, store.dumps(new_tree), force, str(from_tree) if from_tree else None)
    tell(f"{tree}: new {new_tree.structure} tree {name!r}" + (f" copied from {from_tree}" if from_tree else ""))
    _maybe_render(new_tree, render)


@command("add-action")
def add_action(
    ctx: typer.Context,
    tree: Path = TreeArg,
    skill: str = typer.Argument(..., help="Skill name (plugin:Name picks a plugin).", metavar="SKILL", autocompletion=_complete("skills")),
    at: Optional[int] = AtOpt,
    into: Optional[str] = InOpt,
    param: Optional[List[str]] = ParamOpt,
    render: Optional[Path] = RenderOpt,
):
    """Add an action (a robot skill) to the action list S1, or --in a branch or node."""
    name, params = _checked_leaf("action", skill, _parse_params(param))
    _edit(ctx, tree, lambda t: edits.add_leaf(t, "action", name, params, at, into), render)


@command("add-condition")
def add_condition(
    ctx: typer.Context,
    tree: Path = TreeArg,
    condition: str = typer.Argument(..., help="Condition name (a trailing ? is fine).", metavar="CONDITION", autocompletion=_complete("conditions")),
    at: Optional[int] = AtOpt,
    into: Optional[str] = InOpt,
    param: Optional[List[str]] = ParamOpt,
    render: Optional[Path] = RenderOpt,
):
    """Add a condition (goal check) to F0 before the actions, or --in a branch or node."""
    name, params = _checked_leaf("condition", condition, _parse_params(param))
    _edit(ctx, tree, lambda t: edits.add_leaf(t, "condition", name, params, at, into), render)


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
    _edit(ctx, tree, lambda t: edits.add_node(t, kind, into, at, label, memory, policy, options), render)


@command("chain")
def chain(
    ctx: typer.Context,
    tree: Path = TreeArg,
    condition: str = typer.Option(..., "--condition", "-c", help="The check the branch achieves.", autocompletion=_complete("conditions")),
    action: List[str] = typer.Option(..., "--action", "-a", help="An action that achieves it (repeatable, in order).", autocompletion=_complete("skills")),
    replace: Optional[str] = typer.Option(None, "--replace", help="Put the branch in place of this action or branch."),
    at: Optional[int] = AtOpt,
    into: Optional[str] = InOpt,
    render: Optional[Path] = RenderOpt,
):
    """Backward chaining: add fallback[CONDITION?, sequence[ACTION…]]; prints the branch id, then its children's."""
    cond, _ = _checked_leaf("condition", condition, {})
    actions = [_checked_leaf("action", a, {}) for a in action]
    _edit(ctx, tree, lambda t: edits.chain(t, cond, actions, replace, at, into), render)


@command("remove")
def remove(
    ctx: typer.Context,
    tree: Path = TreeArg,
    target: str = typer.Argument(..., help="Id (or unique name) of a condition, action or branch.", metavar="TARGET"),
    render: Optional[Path] = RenderOpt,
):
    """Remove a condition, an action, or a chained or attached branch in full."""
    _edit(ctx, tree, lambda t: edits.remove(t, target), render)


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
    _edit(ctx, tree, lambda t: edits.attach(t, other_tree, name or other_tree.name, str(other), into, at), render)


@command("undo")
def undo(
    ctx: typer.Context,
    tree: Path = TreeArg,
    force: bool = typer.Option(False, "--force", help="Undo even if the file was changed outside btuf."),
    render: Optional[Path] = RenderOpt,
):
    """Revert the last edit (repeatable, back to the tree's creation); the file is restored byte for byte."""
    step_back(ctx, tree, force, render, history.undo, "undone")


def step_back(ctx: typer.Context, tree: Path, force: bool, render: Optional[Path], step, done: str) -> None:
    """Undo or redo (``step``: history.undo or history.redo): restore an earlier text of the
    tree through the write protocol, once it parses as a tree."""
    from .transaction import changing

    _check_render_target(render, tree)
    with changing(tree) as tx:
        current = tx.read()
        text, entry = step(tx.path, current, force, tx.entries)
        try:
            restored = store.loads(text, "the earlier version")
        except BtufError as exc:
            raise BtufError(f"{history.path_for(tree)} is damaged: {exc}; nothing was {done}") from None
        tx.commit(text, {**entry, "command": _invocation(ctx)}, current)
    tell(f"{tree}: {done}")
    if render or os.environ.get("BTUF_RENDER"):
        _maybe_render(restored, render)


# --- reading ----------------------------------------------------------------


@command("show")
def show(
    tree: Path = TreeArg,
    as_json: bool = typer.Option(False, "--json", help="Nested JSON objects instead of a picture."),
):
    """Print the tree (→ sequence, ? fallback, ⇒ parallel, conditions with ?), each node with its id."""
    from . import view

    loaded = store.load(tree)
    if as_json:
        text = view.dumps_deep(view.as_json(loaded))
        print(text.encode("utf-8", "backslashreplace").decode("utf-8"))
    else:
        view.print_tree(loaded)


@command("log")
def log(
    tree: Path = TreeArg,
    as_json: bool = typer.Option(False, "--json", help="One JSON object per line."),
):
    """List the edits, undos, redos and runs recorded for the tree (each change's command line replays it)."""
    store.read_text(tree)  # a clear error for a missing tree
    from .view import printable

    for number, item in enumerate(history.entries(store.target(tree)), 1):
        item = {k: v for k, v in item.items() if k not in ("before", "before_diff")}
        if as_json:
            print_json(item, ensure_ascii=False, sort_keys=True)
            continue
        if item.get("op") == "run":
            where = " ".join(f"{k} {item[k]}" for k in ("simulator", "scene", "seed") if item.get(k) is not None)
            detail = f"{item.get('ticks', '?')} ticks" + (f"; {where}" if where else "")
            if item.get("episodes"):
                detail = f"{item.get('successes', '?')} of {item['episodes']} episodes; " + detail
            fields = (item.get("time", ""), "run", f"{item.get('result', '')} ({detail})")
        else:
            fields = (item.get("time", ""), item.get("op"), item.get("command", ""))
            if "undid_command" in item:  # what it took back, after the command that replays it
                fields += (f"undid {item.get('undid', -1) + 1}: {item['undid_command']}",)
            elif "redid_command" in item:
                fields += (f"redid {item.get('redid', -1) + 1}: {item['redid_command']}",)
        print(f"{number}\t" + "\t".join(printable(str(f)) for f in fields))


@command("stats")
def stats(
    tree: Path = TreeArg,
    as_json: bool = typer.Option(False, "--json", help="JSON with tbtn, ac, rc, depth, kinds."),
):
    """The thesis's objective metrics: TBTN (nodes), AC (edits), RC (runs), depth, counts per kind."""
    from .metrics import metrics

    numbers = metrics(store.load(tree), history.entries(store.target(tree)))
    if as_json:
        print_json(numbers, sort_keys=True)
    else:
        kinds = ", ".join(f"{k} {v}" for k, v in numbers["kinds"].items())
        print(f"TBTN {numbers['tbtn']}\nAC {numbers['ac']}\nRC {numbers['rc']}\ndepth {numbers['depth']}\nkinds {kinds}")


# --- plugins ----------------------------------------------------------------


@command("plugins")
def plugins_cmd(
    as_json: bool = typer.Option(False, "--json", help="JSON instead of a table."),
    check: bool = typer.Option(False, "--check", help="Check the plugins' declarations instead (exit 1 on an error)."),
):
    """List installed plugins, their versions and what each provides (broken ones with their error)."""
    from . import view
    from .plugins import load_registry

    registry = load_registry(_state["no_plugins"])
    if check:
        from .cli_check import check_plugins

        raise typer.Exit(check_plugins(registry, as_json))
    if as_json:
        print_json(view.plugins_json(registry), indent=2)
    else:
        view.print_plugins(registry)


@command("skills")
def skills_cmd(
    as_json: bool = typer.Option(False, "--json", help="JSON instead of a table."),
    simulator: Optional[str] = typer.Option(None, "--simulator", help="Only those that work with this simulator."),
):
    """List actions and conditions with descriptions, parameters and simulators."""
    from . import view
    from .plugins import load_registry, warn_broken

    registry = load_registry(_state["no_plugins"])
    warn_broken(registry)
    if as_json:
        print_json(view.skills_json(registry, simulator), indent=2)
    else:
        view.print_skills(registry, simulator)


def run(argv: Optional[List[str]] = None) -> int:
    """Parse and execute one command line; its exit code: 0 ok, 1 a failed run, 2 bad
    input or usage (one line on stderr), 3 an internal error, 130 interrupted."""
    from typer._click.exceptions import ClickException
    from typer.exceptions import Abort

    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        code = _click_group(argv).main(args=argv, prog_name="btuf", standalone_mode=False)
    except ClickException as exc:  # usage errors
        hint = ""
        ctx = getattr(exc, "ctx", None)
        if ctx is not None:
            hint = f" (see `{ctx.command_path} --help`)"
        error(exc.format_message() + hint)
        return getattr(exc, "exit_code", BAD_INPUT) or BAD_INPUT
    except (Abort, KeyboardInterrupt):
        print("btuf: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        sys.stderr.close()
        return 1
    except Exception as exc:
        if _state["debug"]:
            raise
        error(f"internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)")
        return 3
    return code or 0


def main() -> None:
    """Console entry point (see __main__.py for the one the ``btuf`` script uses)."""
    sys.exit(run())


def _command_named(argv: List[str]) -> Optional[str]:
    """The command word of a command line: btuf's own options come first and take no value."""
    for word in argv:
        if word == "--":
            return None
        if not word.startswith("-"):
            return word
    return None


def _click_group(argv: List[str]):
    """Typer's click group for this command line.

    Typer turns every registered command into a click command on each start, inspecting
    its signature (about 0.5 ms a command). A line that names its command gets only that
    one built; help, shell completion and misspelt commands still see them all."""
    from typer.main import get_command

    every = app.registered_commands
    name = None if os.environ.get("_BTUF_COMPLETE") else _command_named(argv)
    only = [info for info in every if info.name == name]
    if only:
        app.registered_commands = only
    try:
        return get_command(app)
    finally:
        app.registered_commands = every


# Commands that live in their own modules register themselves on ``app`` (cheap imports only).
from . import cli_adapt, cli_check, cli_interchange, cli_render, cli_run  # noqa: E402,F401
