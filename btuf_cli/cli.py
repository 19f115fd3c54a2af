"""The command line: register every command and run one command line.

Each command lives in its own module under ``btuf_cli/commands`` and registers itself
on the app that ``commands/base.py`` defines; importing them here is what makes them
exist. Imports flow one way: this module imports the commands, and they import only
``base``.
"""

from __future__ import annotations

import sys

from btuf_cli.commands import (  # noqa: F401 - importing a command module registers its commands
    adapt, catalog, check, demo, edit, inspect, interchange, learn, render, repair, run as run_cmd, session, share,
    sweep, teach, world,
)
from btuf_cli.commands.base import app, run, state  # noqa: F401 - what callers of btuf_cli.cli use

_state = state  # the name older tests and tools use


def main() -> None:
    """Console entry point (see __main__.py for the one the ``btuf`` script uses)."""
    sys.exit(run())
