"""What every command shares: the Typer app, the ``command`` decorator that turns a
BtufError into one line and its exit code, output helpers, shared options, and the edit
path (load, change, record, replace) that every editing command goes through.

Command modules import this one; ``btuf_cli.cli`` imports the command modules (which
registers them) and runs a command line. Nothing here imports a command module.

stdout carries only what a script captures (ids, JSON, DOT); people get stderr.
Heavy modules (py_trees, pybullet, numpy, graphviz) are imported inside the commands
that need them, never at module level.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
import sys
from pathlib import Path
from typing import List, Optional

import typer

from btuf_cli import __version__
from btuf_cli.document import cache, history, model, store
from btuf_cli.errors import BAD_INPUT, BtufError
from btuf_cli.text import json_text, printable, say

app = typer.Typer(
    name="btuf",
    help="Build and adapt robot behaviour trees step by step (Behaviour Tree Update Framework).",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

state = {"no_plugins": None, "debug": False, "registry": None, "made_by": None}

# Options that mean the same in the commands that start a world from a scene.
SCENE_OPTION = typer.Option(None, "--scene", help="A scene registered by a plugin, or a scene file.")
SEED_OPTION = typer.Option(0, "--seed", help="Seed of the world's randomization.")
#: The options a world file also says (``--world``): given, they must agree with it.
WORLD_SAYS = ("scene", "simulator", "seed")


def given_options(ctx: typer.Context, names: tuple = WORLD_SAYS) -> dict:
    """The options of ``names`` the user set on the command line (name → value)."""
    return {name: ctx.params[name] for name in names if ctx.get_parameter_source(name).name != "DEFAULT"}


def command_group(name: str, help: str) -> typer.Typer:
    """A group of subcommands (`btuf world …`, `btuf demo …`), registered on the app."""
    group = typer.Typer(name=name, help=help, no_args_is_help=True,
                        context_settings={"help_option_names": ["-h", "--help"]})
    app.add_typer(group, name=name)
    return group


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
    disable_plugin: Optional[List[str]] = typer.Option(
        None, "--disable-plugin", metavar="NAME",
        help="Do not load this plugin (repeatable; also BTUF_DISABLE_PLUGINS=a,b)."),
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks of internal errors and failing skills."),
):
    """btuf: build and adapt robot behaviour trees step by step."""
    if no_plugins:
        state["no_plugins"] = True
    if disable_plugin:
        from btuf_cli.plugins.registry import DISABLE_VARIABLE, disabled_names

        # The variable is what the registry, its cache key and every worker process read;
        # ``run`` puts it back when the command ends.
        os.environ[DISABLE_VARIABLE] = ",".join(sorted({*disabled_names(), *disable_plugin}))
    state["registry"] = None
    state["debug"] = debug or bool(os.environ.get("BTUF_DEBUG"))
    from btuf_cli.learning import skillfile

    skillfile.beside(())  # until the command's TREE says where it lies (``trees_given``)


def command(name: str, on: Optional[typer.Typer] = None, **kwargs):
    """Register a command (on ``app``, or the sub-app ``on``) whose BtufError becomes one
    line on stderr and its exit code, and whose Ctrl-C becomes one line and exit 130 (Typer
    would make it exit 130 without a word)."""

    def wrap(fn):
        @functools.wraps(fn)
        def run(*args, **kw):
            try:
                return fn(*args, **kw)
            except BtufError as exc:
                if exc.details and state["debug"]:
                    print(exc.details, file=sys.stderr, end="")
                error(str(exc))
                raise typer.Exit(exc.code) from None
            except KeyboardInterrupt:
                say("btuf: interrupted")
                raise typer.Exit(130) from None

        return (on or app).command(name, **kwargs)(run)

    return wrap


def error(message: str) -> None:
    """One line on stderr; what the user gave is shown with control characters escaped."""
    print(f"btuf: error: {printable(message)}", file=sys.stderr)


def print_json(data, **options) -> None:
    text = json_text(data, **options)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:  # a file name that is not UTF-8: escaped, still valid JSON
        text = json_text(data, **{**options, "ensure_ascii": True})
    print(text)


def tell(message: str) -> None:
    """Human feedback: stderr, and only when someone is looking."""
    if sys.stderr.isatty():
        say(message)


# --- shared options ---------------------------------------------------------

def trees_given(value):
    """The callback of every TREE argument: learned skills are also found in the skills/
    folder beside the tree (or each tree), whatever the current folder."""
    from btuf_cli.learning import skillfile

    if value is not None:
        skillfile.beside(value if isinstance(value, (list, tuple)) else [value])
    return value


TreeArg = typer.Argument(..., help="The tree file (TOML).", metavar="TREE", callback=trees_given)


def complete(kind: str):
    def complete(incomplete: str):
        from btuf_cli.plugins.registry import registry_cached

        try:
            names = registry_cached(state["no_plugins"]).names(kind)
        except Exception:
            return []
        bare = incomplete.rstrip("?")
        return [n for n in names if n.startswith(bare)]

    return complete


RenderOpt = typer.Option(None, "--render", help="Re-render the tree to this picture after the edit (or BTUF_RENDER).")
AtOpt = typer.Option(None, "--at", help="0-based position in the list (default: append).")
InOpt = typer.Option(None, "--in", help="Add inside this node (id) instead of the guided list.")
ParamOpt = typer.Option(None, "--param", "-p", help="key=value, repeatable; stored typed.")


def invocation(ctx: typer.Context) -> str:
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


def edit(ctx: typer.Context, path: Path, change, render: Optional[Path], inputs: tuple = ()) -> None:
    """Load, change, record and atomically replace a tree under its lock; print new ids
    (the write protocol is transaction.py's). ``inputs``: other files the edit reads."""
    from btuf_cli.document.transaction import changing

    check_render_target(render, path, *inputs)
    with changing(path) as tx:
        before = tx.read()
        made_by = state["made_by"]
        if made_by is not None and before != made_by["before"]:
            raise BtufError(f"{path} was changed while btuf {made_by['by']} ran; the edit was not made")
        tree = store.loads(before, str(path))
        tree = dataclasses.replace(tree, spent=history.spent(tx.entries))  # ids are never reused
        new_tree, created = change(tree)
        if new_tree is tree:  # nothing to change (a setting that already has its value)
            tell(f"{path}: unchanged")
            return
        model.check_changes(tree, new_tree)
        after, doc = store.serialize(new_tree)
        moved_on = {k: n for k, n in new_tree.counters.items() if n > tree.counters.get(k, 0)}
        entry = history.edit_entry(invocation(ctx), created, before, after, moved_on)
        if made_by is not None:  # `btuf log` names the command that chose the edit
            entry["by"] = made_by["by"]
        tx.commit(after, entry, before, deliver=lambda: _deliver(created))
    cache.keep_parsed_tree(after, doc)  # so the next command on a large tree skips parsing
    tell(f"{path}: {ctx.info_name} done" + (f" ({', '.join(created)})" if created else ""))
    maybe_render(new_tree, render)


def _deliver(created: list[str]) -> None:
    """Print the new ids and make sure they left (before the tree is replaced): an edit
    whose ids a script cannot read did not happen, so the script may safely retry it."""
    try:
        if created:
            sys.stdout.write("".join(f"{node_id}\n" for node_id in created))
        sys.stdout.flush()
    except OSError as exc:
        raise BtufError(f"cannot write the new ids to stdout ({exc.strerror or exc}); the edit was not made") from None


def check_render_target(render: Optional[Path], tree: Path, *inputs: tuple) -> None:
    """The picture drawn after an edit (``--render`` or BTUF_RENDER) may replace neither the
    tree nor another of the command's ``inputs`` (path, description), nor a file of btuf's."""
    from btuf_cli.document import outputs

    target = render or os.environ.get("BTUF_RENDER")
    if target:
        outputs.refuse(Path(target), "the picture", [(tree, "the tree"), *inputs])


def maybe_render(tree, render: Optional[Path]) -> None:
    target = render or os.environ.get("BTUF_RENDER")
    if not target:
        return
    from btuf_cli.pictures.render import render_to_file

    try:
        render_to_file(tree, Path(target))
    except BtufError as exc:  # the edit itself is saved; say so rather than fail it
        say(f"btuf: warning: the edit was saved, but the picture was not drawn: {exc}")


def edit_registry():
    """The registry's cached copy for this command, read (and broken plugins warned about) once."""
    if state.get("registry") is None:
        from btuf_cli.plugins.registry import registry_cached, warn_broken

        state["registry"] = registry_cached(state["no_plugins"])
        warn_broken(state["registry"])
    return state["registry"]


def checked_leaf(kind: str, text: str, params: dict, old: dict | None = None) -> tuple[str, dict]:
    """Validate a leaf's name and parameters against the installed plugins; the name comes
    back as ``plugin:Name`` where the leaf is to record its plugin (Registry.pin). ``old``:
    the parameters of the leaf it replaces, kept where the new skill declares them and
    accepts their values (``params`` given now win), so a swap of plugins loses no setting."""
    registry = edit_registry()
    entry, plugin = registry.pin("skills" if kind == "action" else "conditions", text)
    kept = {}
    for key, value in (old or {}).items():
        if key in params or key not in {p["name"] for p in entry.params}:
            continue
        try:
            kept.update(registry.check_params(entry, {key: value}))
        except BtufError as exc:
            say(f"btuf: warning: {key} = {value!r} is not kept: {exc}")
    return (f"{plugin}:" if plugin else "") + entry.name, {**kept, **registry.check_params(entry, params)}


def parse_params(pairs):
    from btuf_cli.document.params import parse

    return parse(pairs)


# --- creating ---------------------------------------------------------------


def create(ctx: typer.Context, tree: Path, text: str, force: bool, copied_from: Optional[str] = None,
           inputs: tuple = (), learned_from: Optional[list] = None) -> None:
    """Write a new tree and start its history (``new``, ``import``, ``learn``): one ``new``
    entry, noting where a copy came from or the demonstrations it was learned from; with
    ``force`` an existing tree is replaced, but never one of the command's ``inputs`` (path,
    description) nor another kind of btuf's files."""
    from btuf_cli.document import outputs
    from btuf_cli.document.transaction import changing

    outputs.refuse(tree, "the tree", inputs, own=outputs.TREE)
    with changing(tree) as tx:
        if tx.exists() and not force:
            raise BtufError(f"{tree} already exists (use --force to overwrite it)")
        if tx.path.is_dir():
            raise BtufError(f"{tree} is a folder")
        current = tx.read() if tx.exists() else None
        entry = {"op": "new", "command": invocation(ctx)}
        if copied_from:
            entry["from"] = copied_from
        if learned_from:
            entry["demos"] = learned_from
        tx.commit(text, entry, current)


def step_back(ctx: typer.Context, tree: Path, force: bool, render: Optional[Path], step, done: str) -> None:
    """Undo or redo (``step``: history.undo or history.redo): restore an earlier text of the
    tree through the write protocol, once it parses as a tree."""
    from btuf_cli.document.transaction import changing

    check_render_target(render, tree)
    with changing(tree) as tx:
        current = tx.read()
        text, entry = step(tx.path, current, force, tx.entries)
        try:
            restored = store.loads(text, "the earlier version")
        except BtufError as exc:
            raise BtufError(f"{history.path_for(tree)} is damaged: {exc}; nothing was {done}") from None
        tx.commit(text, {**entry, "command": invocation(ctx)}, current)
    tell(f"{tree}: {done}")
    if render or os.environ.get("BTUF_RENDER"):
        maybe_render(restored, render)


# --- running one command line -------------------------------------------------


@contextlib.contextmanager
def made_by(command: str, before: str):
    """Edits made meanwhile are recorded as chosen by ``command`` (``"by"`` in the history
    entry), and only on a tree whose text is still ``before``: what that command evaluated."""
    state["made_by"] = {"by": command, "before": before}
    try:
        yield
    finally:
        state["made_by"] = None


def _interrupted(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is among the causes of ``exc``."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def run(argv: Optional[List[str]] = None) -> int:
    """Parse and execute one command line; its exit code: 0 ok, 1 a failed run, 2 bad
    input or usage (one line on stderr), 3 an internal error, 130 interrupted."""
    from typer._click.exceptions import ClickException
    from typer.exceptions import Abort

    argv = sys.argv[1:] if argv is None else list(argv)
    disabled = os.environ.get("BTUF_DISABLE_PLUGINS")  # --disable-plugin extends it for this line only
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
        say("btuf: interrupted")
        return 130
    except BrokenPipeError:
        sys.stderr.close()
        return 1
    except Exception as exc:
        if _interrupted(exc):  # Ctrl-C inside an import: Python may wrap it (RuntimeError from __set_name__)
            say("btuf: interrupted")
            return 130
        if state["debug"]:
            raise
        error(f"internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)")
        return 3
    finally:
        if disabled is None:
            os.environ.pop("BTUF_DISABLE_PLUGINS", None)
        else:
            os.environ["BTUF_DISABLE_PLUGINS"] = disabled
    return code or 0


def _command_named(argv: List[str]) -> Optional[str]:
    """The command word of a command line: btuf's own options come first, and only
    ``--disable-plugin`` takes a value."""
    words = iter(argv)
    for word in words:
        if word == "--":
            return None
        if word == "--disable-plugin":
            next(words, None)
        elif not word.startswith("-"):
            return word
    return None


def _click_group(argv: List[str]):
    """Typer's click group for this command line.

    Typer turns every registered command into a click command on each start, inspecting
    its signature (about 0.5 ms a command). A line that names its command gets only that
    one built; help, shell completion and misspelt commands still see them all."""
    name = None if os.environ.get("_BTUF_COMPLETE") else _command_named(argv)
    return _built_group(name, len(app.registered_commands), len(app.registered_groups))


@functools.lru_cache(maxsize=None)
def _built_group(name: Optional[str], _commands: int, _groups: int):
    """The click group for command ``name`` (all of them for None), built once a process:
    a session and other in-process callers run many lines (4 ms a line saved). The
    counts of registered commands are in the key, so one registered later is seen."""
    from typer.main import get_command

    every, groups = app.registered_commands, app.registered_groups
    only = [info for info in every if info.name == name]
    group = [info for info in groups if info.name == name]
    if only or group:
        app.registered_commands, app.registered_groups = only, group
    try:
        return get_command(app)
    finally:
        app.registered_commands, app.registered_groups = every, groups


# Commands that live in their own modules register themselves on ``app`` (cheap imports only).


@contextlib.contextmanager
def simulator_output_to_stderr():
    """Simulators written in C print on file descriptor 1 (PyBullet's window talks a lot);
    stdout belongs to btuf's own output (--json), so point fd 1 at stderr meanwhile.
    Worker processes started inside inherit it."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
