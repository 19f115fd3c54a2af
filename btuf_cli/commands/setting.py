"""The `set` command (registered on btuf's app): change a setting stored in the tree file."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from btuf_cli.commands.base import RenderOpt, TreeArg, edit, command
from btuf_cli.document.settings import SETTINGS


@command("set")
def set_cmd(
    ctx: typer.Context,
    tree: Path = TreeArg,
    setting: str = typer.Argument(..., help=f"The setting: {', '.join(SETTINGS)}.", metavar="SETTING"),
    value: str = typer.Argument(..., help="true or false (on/off, yes/no).", metavar="VALUE"),
    render: Optional[Path] = RenderOpt,
):
    """Change a setting stored in the tree file: require-goal true|false (`btuf run` then exits 1
    when the tree succeeds but its goal does not hold). An edit like any other: undo reverts it."""
    from btuf_cli.document import settings

    edit(ctx, tree, lambda t: settings.change(t, setting, value), render)
