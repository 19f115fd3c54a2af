"""Commands that list what the installed plugins provide: plugins, skills."""

from __future__ import annotations

from typing import Optional

import typer

from btuf_cli.commands.base import command, print_json, state


@command("plugins")
def plugins_cmd(
    as_json: bool = typer.Option(False, "--json", help="JSON instead of a table."),
    check: bool = typer.Option(False, "--check", help="Check the plugins' declarations instead (exit 1 on an error)."),
):
    """List installed plugins, their versions, what each provides and the names they share;
    exit 1 when a plugin is broken (--check: whether their declarations hold together)."""
    from btuf_cli.commands import view
    from btuf_cli.plugins.registry import load_registry

    registry = load_registry(state["no_plugins"])
    if check:
        from btuf_cli.commands.check import check_plugins

        raise typer.Exit(check_plugins(registry, as_json))
    if as_json:
        print_json(view.plugins_json(registry), indent=2)
    else:
        view.print_plugins(registry)
    if registry.broken():
        raise typer.Exit(1)


@command("skills")
def skills_cmd(
    as_json: bool = typer.Option(False, "--json", help="JSON instead of a table."),
    simulator: Optional[str] = typer.Option(None, "--simulator", help="Only those that work with this simulator."),
):
    """List actions and conditions with descriptions, parameters and simulators."""
    from btuf_cli.commands import view
    from btuf_cli.plugins.registry import load_registry, warn_broken

    registry = load_registry(state["no_plugins"])
    warn_broken(registry)
    if as_json:
        print_json(view.skills_json(registry, simulator), indent=2)
    else:
        view.print_skills(registry, simulator)
