"""The command line: register every command and run one command line.

Each command lives in its own module under ``btuf_cli/commands`` and registers itself
on the app that ``commands/base.py`` defines; importing them here is what makes them
exist. Imports flow one way: this module imports the commands, and they import only
``base``.
"""

from __future__ import annotations

import os
import sys
from typing import List, Optional

from btuf_cli.commands import catalog, check, edit, inspect, interchange, render, run as run_cmd, setting  # noqa: F401
from btuf_cli.commands.base import app, error, state
from btuf_cli.errors import BAD_INPUT

_state = state  # the name older tests and tools use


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
