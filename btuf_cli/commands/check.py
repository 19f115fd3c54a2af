"""The `check` command (registered on btuf's app): a tree's mistakes, found from the facts
its skills declare, in milliseconds and without a simulator.

Findings go to stderr, one a line (JSON on stdout with --json); the exit code is 1 when
there is an error (or, with --strict, a warning). It reads the registry's cached plain
data, as edits do, so it imports neither plugins nor py_trees.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path
from typing import List, Optional

import typer

from btuf_cli.commands.base import TreeArg, edit, state, command, print_json
from btuf_cli.errors import BtufError
from btuf_cli.text import printable, say

_COLOUR = {"error": "31", "warning": "33", "note": "36"}


@command("check")
def check_cmd(
    ctx: typer.Context,
    tree: Path = TreeArg,
    simulator: str = typer.Option("pybullet", "--simulator", help="Check against this simulator's skills and start."),
    scene: Optional[str] = typer.Option(
        None, "--scene", help="Start as in this scene (a name or a file); default: what every registered scene shares."
    ),
    as_json: bool = typer.Option(False, "--json", help="One JSON object with every finding on stdout."),
    strict: bool = typer.Option(False, "--strict", help="Exit 1 on a warning too."),
    ignore: Optional[List[str]] = typer.Option(
        None, "--ignore", help="Leave out a rule's findings, RULE or RULE@NODE (repeatable)."
    ),
    save: bool = typer.Option(False, "--save", help="Also record the --ignore entries in the tree's check.ignore."),
):
    """Check the tree against the skills' declared facts: preconditions, sub-goals, goals, dead parts, pitfalls."""
    from btuf_cli.analysis import check
    from btuf_cli.document import store
    from btuf_cli.running.episodes import resolve_scene
    from btuf_cli.plugins.registry import registry_cached, warn_broken

    ignored = check.parse_ignore(ignore)
    if save:
        if not ignored:
            raise BtufError("--save records --ignore entries: give at least one")
        edit(ctx, tree, lambda t: (_with_ignored(t, ignored), []), None)
        ignored = ()
    document = store.load(tree)
    registry = registry_cached(state["no_plugins"])
    warn_broken(registry)
    if simulator not in registry.entries["simulators"]:
        from btuf_cli.sharing.requirements import unknown_simulator

        raise BtufError(unknown_simulator(simulator, registry))
    scene_name = resolve_scene(registry, simulator, scene)[0] if scene is not None else None
    report = check.check(document, registry, simulator, scene_name, target=str(tree), ignore=ignored)
    counts = {s: report.count(s) for s in check.SEVERITIES}
    if as_json:
        print_json({"tree": str(tree), "simulator": simulator, "scene": scene_name,
                    **{f"{s}s": n for s, n in counts.items()}, "ignored": report.ignored,
                    "findings": [f.as_json() for f in report.findings]}, ensure_ascii=False)
    else:
        print_findings(report.findings)
        scenes = any(e.simulator == simulator for entries in registry.entries["scenes"].values() for e in entries)
        where = simulator + (f", scene {scene_name}" if scene_name else ", any registered scene" if scenes else "")
        summary = ", ".join(f"{n} {s}{'' if n == 1 else 's'}" for s, n in counts.items())
        extra = f", {report.ignored} ignored" if report.ignored else ""
        say(f"{tree}: {summary}{extra} ({where})")
    failed = counts["error"] or (strict and counts["warning"])
    raise typer.Exit(1 if failed else 0)


def check_plugins(registry, as_json: bool) -> int:
    """`btuf plugins --check`: the plugins' own declarations; the exit code (1 on an error)."""
    from btuf_cli.analysis.check import check_plugins as findings_of

    findings = findings_of(registry)
    errors = sum(f.severity == "error" for f in findings)
    if as_json:
        print_json({"errors": errors, "warnings": len(findings) - errors,
                    "findings": [f.as_json("subject") for f in findings]}, ensure_ascii=False)
    else:
        print_findings(findings)
        plugins = len([p for p in registry.plugins if not p.disabled])
        print(f"{plugins} plugin{'s' if plugins != 1 else ''} checked: {errors} error{'s' if errors != 1 else ''}, "
              f"{len(findings) - errors} warning{'s' if len(findings) - errors != 1 else ''}", file=sys.stderr)
    return 1 if errors else 0


def _with_ignored(tree, entries: tuple):
    for entry in entries:
        node = entry.partition("@")[2]
        if node and node not in tree.nodes:
            raise BtufError(f"--ignore {entry!r}: no node {node!r} in this tree (see `btuf show`)")
    merged = tuple(dict.fromkeys(tree.ignore + entries))
    return dataclasses.replace(tree, ignore=merged)


def print_findings(findings) -> None:
    """One line a finding on stderr; the severity coloured on a terminal (unless NO_COLOR)."""
    colour = sys.stderr.isatty() and not os.environ.get("NO_COLOR")
    for finding in findings:
        line = printable(finding.line())  # it quotes node, plugin and file names
        if colour:
            code = _COLOUR[finding.severity]
            line = f"\033[{code}m{finding.severity}\033[0m{line[len(finding.severity):]}"
        print(line, file=sys.stderr)
