"""The `export` and `import` commands (registered on btuf's app): BehaviorTree.CPP 4 XML
and Groot2 ``.btlog`` logs, and the ``.btlog`` of ``run --btlog``.

The XML code (``btuf_cli.interchange``, defusedxml) is imported inside the commands, so
edit commands never load it.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

from btuf_cli.commands.base import TreeArg, check_render_target, maybe_render, state, command, create, tell
from btuf_cli.errors import BtufError
from btuf_cli.text import say


def _notes(notes, word: str = "note") -> None:
    for note in notes:
        say(f"btuf: {word}: {note}")


def _writable(path: Path) -> None:
    if path.is_dir():
        raise BtufError(f"{path}: is a folder")


@command("export")
def export_cmd(
    tree: Path = TreeArg,
    output: str = typer.Option(
        "-", "--output", "-o", help="FILE.xml (BehaviorTree.CPP 4), FILE.btlog (with --trace: a Groot2 log), "
                                    "or - for the XML on stdout."),
    trace: Optional[Path] = typer.Option(
        None, "--trace", help="A JSON Lines trace from `btuf run --trace`: write it as a Groot2 .btlog."),
    check: bool = typer.Option(
        False, "--check", help="Load the XML with BehaviorTree.CPP itself (needs behaviortreepy); exit 1 if it refuses."),
):
    """Write the tree as BehaviorTree.CPP 4 XML (Groot2 opens it), or a run's trace as a Groot2 log."""
    from btuf_cli.document import outputs, store
    from btuf_cli.plugins.registry import registry_cached

    if trace is not None:
        from btuf_cli.interchange import btlog

        if output == "-":
            raise BtufError("--trace writes a binary Groot2 log: give -o FILE.btlog")
        btlog.checked_path(output)
        if check:
            raise BtufError("--check is for XML exports, not .btlog logs")
    elif output != "-" and not output.endswith(".xml"):
        hint = " (a .btlog needs --trace TRACE.jsonl)" if output.endswith(".btlog") else ""
        raise BtufError(f"{output}: the export must end in .xml, or be - for stdout{hint}")
    if output != "-":
        outputs.refuse(output, "the export", [(tree, "the tree"), (trace, "the trace")],
                       own=outputs.BTLOG if trace is not None else None)
        _writable(Path(output))
    loaded = store.load(tree)
    from btuf_cli.interchange import btcpp_xml

    result = btcpp_xml.export(loaded, registry_cached(state["no_plugins"]))
    _notes(result.notes)
    if trace is not None:
        _write_trace_log(loaded, tree, trace, Path(output), result)
        return
    from btuf_cli.interchange import btcpp_xml

    text = btcpp_xml.to_text(result)
    if output == "-":
        sys.stdout.write(text)
    else:
        store.write_atomic(Path(output), text)
        tell(f"{output}: BehaviorTree.CPP 4 XML of {tree}")
    if check:
        from btuf_cli.interchange import btcpp_check

        btcpp_check.check(text)
        tell("BehaviorTree.CPP loads it")


def _write_trace_log(loaded, tree: Path, trace: Path, output: Path, result) -> None:
    from btuf_cli.pictures import render
    from btuf_cli.interchange import btlog

    changes = render.read_trace(trace)
    unknown = render.check_trace(loaded, changes, str(trace))
    if unknown:
        say(f"btuf: warning: {trace} names {len(unknown)} node(s) not in {tree} ({render.few(unknown)}); "
            "was the tree edited after the run? They are left out.")
    btlog.write_log(output, result, [(c.time, c.node, c.new, c.episode) for c in changes])
    tell(f"{output}: Groot2 log of {trace}")


@command("import")
def import_cmd(
    ctx: typer.Context,
    source: Path = typer.Argument(..., help="A BehaviorTree.CPP 3 or 4 XML file.", metavar="FILE"),
    output: Path = typer.Option(..., "--output", "-o", help="The tree file (TOML) to create."),
    tree_id: Optional[str] = typer.Option(None, "--tree", help="Which <BehaviorTree> ID (default: the main tree)."),
    allow_unknown: bool = typer.Option(
        False, "--allow-unknown", help="Import nodes btuf cannot run as placeholders that `btuf run` reports."),
    name: Optional[str] = typer.Option(None, "--name", help="The tree's name (default: the output file's stem)."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing tree file."),
    render: Optional[Path] = typer.Option(None, "--render", help="Also draw the tree to this picture."),
):
    """Create a tree from a BehaviorTree.CPP XML file (includes followed, SubTrees inlined); starts its history."""
    from btuf_cli.document import store
    from btuf_cli.interchange import btcpp_import
    from btuf_cli.plugins.registry import registry_cached

    if output.exists() and not force:
        raise BtufError(f"{output} already exists (use --force to overwrite it)")
    if output.is_dir():
        raise BtufError(f"{output} is a folder")
    documents = btcpp_import.load(source)
    read = [(document.path, "the imported XML file") for document in documents]
    check_render_target(render, output, *read)
    result = btcpp_import.convert(documents, registry_cached(state["no_plugins"]), tree_id=tree_id,
                                  name=name or output.stem, allow_unknown=allow_unknown)
    create(ctx, output, store.dumps(result.tree), force, copied_from=str(source), inputs=read)
    _notes(result.notes, "warning")
    tell(f"{output}: imported {len(result.tree.nodes)} nodes from {source} as a {result.tree.structure} tree")
    maybe_render(result.tree, render)
