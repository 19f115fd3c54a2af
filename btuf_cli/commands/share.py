"""Sharing a tree with what it needs: `requires`, `pack`, `unpack`; and `init-plugin`,
which starts a plugin from the shipped examples (the work is in ``btuf_cli.sharing``)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from btuf_cli.commands.base import TreeArg, command, edit_registry, print_json, tell
from btuf_cli.errors import BtufError
from btuf_cli.text import printable, say


def _leaves(item: dict) -> str:
    return f" (leaves {' '.join(item['leaves'])})" if item.get("leaves") else ""


def needs_lines(needs: dict) -> list[str]:
    """What a tree needs, one line each, saying where each is missing how to get it."""
    from btuf_cli.sharing.requirements import pip_command

    lines = []
    for p in needs["plugins"]:
        got = f"{p['distribution'] or '?'} {p['version']}" if p["installed"] else "not installed"
        if not p["installed"]:
            command = pip_command(p["distribution"], p["spec"])
            got += f": {command}" if command else " (btuf does not know its distribution)"
        spec = f", needs {p['spec']}" if p["spec"] and p["installed"] else ""
        lines.append(f"plugin {p['plugin']}: {got}{spec}{_leaves(p)}")
    for s in needs["skills"]:
        got = (f"{s['file']} sha256 {s['sha256']}" if s["installed"]
               else "missing: unpack the bundle or teach it")
        lines.append(f"learned skill {s['name']}: {got}{_leaves(s)}")
    for s in needs["scenes"]:
        if s["plugin"]:
            got = f"registered by plugin {s['plugin']}"
        elif s["file"]:
            got = f"file {s['file']} sha256 {s['sha256']}"
        else:
            got = "a scene file that is not here"
        lines.append(f"scene {s['scene']} ({s['simulator']}): {got}")
    return lines


@command("requires")
def requires_cmd(
    tree: Path = TreeArg,
    as_json: bool = typer.Option(False, "--json", help="JSON instead of lines."),
):
    """What the tree needs on another machine: the plugins its leaves record (with the
    versions installed here), its learned skills (with fingerprints) and the scenes its
    runs used. Exit 1 when something is missing here."""
    from btuf_cli.document import store
    from btuf_cli.sharing import requirements

    needs = requirements.of(store.load(tree), tree, edit_registry())
    if as_json:
        print_json(needs, indent=2)
    else:
        for line in needs_lines(needs):
            print(printable(line))
    if any(not item["installed"] for items in needs.values() for item in items):
        raise typer.Exit(1)


@command("pack")
def pack_cmd(
    tree: Path = TreeArg,
    output: Path = typer.Option(..., "--output", "-o", help="The bundle to write: NAME.btuf (a zip file)."),
    with_history: bool = typer.Option(False, "--with-history", help="Pack the tree's history too (undo, log, stats)."),
    with_world: Optional[Path] = typer.Option(None, "--with-world", help="Pack this world file too (`run --world`)."),
):
    """Write one bundle with the tree, its learned skills, the scene files its runs used, the
    BehaviorTree.CPP export and a manifest of what it needs (versions and fingerprints)."""
    from btuf_cli.sharing import bundle

    packed = bundle.pack(tree, output, edit_registry(), with_history, with_world)
    for note in packed.notes:
        say(f"btuf: note: {note}")
    tell(f"{output}: {len(packed.members) + 1} files: {', '.join(sorted(packed.members))}, manifest.json")


@command("unpack")
def unpack_cmd(
    source: Path = typer.Argument(..., help="The bundle (NAME.btuf).", metavar="BUNDLE"),
    folder: Optional[Path] = typer.Option(None, "--dir", "-d", help="A new (or empty) folder; default: NAME."),
):
    """Check a bundle whole (names, sizes, fingerprints, versions), then unpack it into a new
    folder; prints the tree's path and says what must still be installed. Runs no code."""
    from btuf_cli.sharing import bundle
    from btuf_cli.sharing.requirements import pip_command

    if folder is None:
        if source.suffix != bundle.SUFFIX:
            raise BtufError(f"{source}: a bundle's name ends in {bundle.SUFFIX} (or give -d DIR)")
        folder = source.with_suffix("")
    done = bundle.unpack(source, folder, edit_registry())
    print(printable(done.tree))
    say(f"btuf: unpacked {source} into {done.folder}")
    for item in done.to_install:
        command = pip_command(item.get("distribution"), item.get("spec"))
        say(f"btuf: still to install: plugin {item['plugin']}" + (f": {command}" if command else ""))
    scenes = [s for s in done.manifest["requires"]["scenes"] if isinstance(s, dict) and s.get("file")]
    for scene in scenes:
        say(f"btuf: its runs used the scene {done.folder / scene['file']} (--scene)")


@command("init-plugin")
def init_plugin_cmd(
    name: str = typer.Argument(..., help="The plugin's name (lowercase): package btuf_NAME, distribution btuf-NAME.",
                               metavar="NAME"),
    simulator: str = typer.Option("null", "--simulator", help="Start from the example for this simulator: null or pybullet."),
    output: Optional[Path] = typer.Option(None, "--output", "-o", help="A new (or empty) folder; default: btuf-NAME."),
):
    """Write a ready plugin package made from btuf's example plugins (pyproject with the
    entry point, a skill, a condition with facts, a test that runs the skill, a README);
    prints its folder."""
    from btuf_cli.sharing import scaffold

    folder = output if output is not None else Path("btuf-" + name.replace("_", "-"))
    files = scaffold.write(folder, name, simulator, edit_registry())
    print(printable(folder))
    say(f"btuf: wrote {len(files)} files into {folder}; next: pip install -e {folder} && btuf plugins --check "
        f"&& python -m pytest {folder / 'tests'}")
