"""Commands that read a tree and its history: show, log, stats."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from btuf_cli.commands.base import TreeArg, command, print_json
from btuf_cli.document import history, store


@command("show")
def show(
    tree: Path = TreeArg,
    as_json: bool = typer.Option(False, "--json", help="Nested JSON objects instead of a picture."),
):
    """Print the tree (→ sequence, ? fallback, ⇒ parallel, conditions with ?), each node with its id."""
    from btuf_cli.commands import view

    loaded = store.load(tree)
    if as_json:
        from btuf_cli.text import escaped_json

        text = escaped_json(view.dumps_deep(view.as_json(loaded)))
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
    from btuf_cli.text import printable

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
            goal = {True: ", goal held", False: ", goal not held"}.get(item.get("goal_met"), "")
            fields = (item.get("time", ""), "run", f"{item.get('result', '')}{goal} ({detail})")
        else:
            fields = (item.get("time", ""), item.get("op"), item.get("command", ""))
            if "undid_command" in item:  # what it took back, after the command that replays it
                fields += (f"undid {item.get('undid', -1) + 1}: {item['undid_command']}",)
            elif "redid_command" in item:
                fields += (f"redid {item.get('redid', -1) + 1}: {item['redid_command']}",)
            elif "by" in item:  # an edit another btuf command chose (btuf repair)
                fields += (f"made by btuf {item['by']}",)
        print(f"{number}\t" + "\t".join(printable(str(f)) for f in fields))


@command("stats")
def stats(
    tree: Path = TreeArg,
    as_json: bool = typer.Option(False, "--json", help="JSON with tbtn, ac, rc, goal_held, depth, kinds."),
    scene: Optional[str] = typer.Option(None, "--scene", help="Count only the runs on this scene (RC, goal-held), "
                                        "as the scene's name or path was given to `run`."),
):
    """The thesis's objective metrics: TBTN (nodes), AC (edits), RC (runs), goal-held, depth, counts per kind."""
    from btuf_cli.document.metrics import metrics

    numbers = metrics(store.load(tree), history.entries(store.target(tree)), scene)
    if as_json:
        print_json(numbers, sort_keys=True)
    else:
        kinds = ", ".join(f"{k} {v}" for k, v in numbers["kinds"].items())
        print(f"TBTN {numbers['tbtn']}\nAC {numbers['ac']}\nRC {numbers['rc']}\ngoal-held {numbers['goal_held']}\n"
              f"depth {numbers['depth']}\nkinds {kinds}")
