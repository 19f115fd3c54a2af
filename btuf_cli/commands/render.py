"""The `render` command (registered on btuf's app).

``btuf render TREE -o FILE`` draws a tree in the thesis's notation; the format comes
from FILE's suffix (.png, .svg, .pdf through Graphviz's ``dot``; .dot needs no binary);
``-o -`` writes the DOT text to stdout. ``--trace`` colours nodes by a run's statuses.
The render module itself is imported only inside the command.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from btuf_cli.commands.base import TreeArg, command
from btuf_cli.errors import BtufError
from btuf_cli.text import say


@command("render")
def render(
    tree: Path = TreeArg,
    output: str = typer.Option(
        "-",
        "--output",
        "-o",
        help="Picture to write: .png, .svg, .pdf (need Graphviz's dot) or .dot; - for DOT on stdout.",
    ),
    trace: Optional[Path] = typer.Option(
        None, "--trace", help="A JSON Lines trace from `btuf run --trace`: colour nodes by their last status."
    ),
    tick: Optional[int] = typer.Option(None, "--tick", help="With --trace: show the statuses at tick N."),
    episode: Optional[int] = typer.Option(
        None, "--episode", help="With --trace of several episodes or runs: which one (default: the last)."
    ),
    rankdir: str = typer.Option(
        "auto", "--rankdir", help="TB (top down), LR (left to right) or auto (LR for trees with many leaves)."
    ),
):
    """Draw the tree in the thesis's notation (→ ? ⇒, shaded actions, oval conditions?), ids under labels.

    --trace colours every node by its last status in a run."""
    from btuf_cli.pictures import ahead
    from btuf_cli.document import outputs, store
    from btuf_cli.pictures import render as r

    rankdir = r.checked_rankdir(rankdir)  # before any work
    r.output_format(output)  # a bad suffix is the first thing said
    outputs.refuse(output, "the picture", [(tree, "the tree"), (trace, "the trace")])
    if (tick is not None or episode is not None) and trace is None:
        raise BtufError(f"{'--tick' if tick is not None else '--episode'} needs --trace FILE")
    if tick is not None and tick < 0:
        raise BtufError("--tick must be 0 or more")
    if trace is None and rankdir == "AUTO":
        begun = ahead.take(tree, output)
        if begun is not None:
            with begun:
                begun.finish()
            return
    with r.Drawing(output) as drawing:  # a bad suffix fails here, before any work; dot starts meanwhile
        loaded = store.load(tree)
        states = caption = None
        if trace is not None:
            states, caption = _statuses(loaded, tree, trace, tick, episode)
        drawing.start(loaded, states=states, caption=caption, rankdir=rankdir)
        drawing.finish()


def _statuses(loaded, tree: Path, trace: Path, tick: Optional[int], episode: Optional[int]):
    """The nodes' statuses from a trace (at ``tick``; of one episode), and the caption."""
    from btuf_cli.pictures import render as r

    every = r.read_trace(trace)
    changes, which = r.select_episode(every, episode, str(trace))
    if which is not None and episode is None:
        say(f"btuf: note: {trace} holds {len(r.episodes(every))} {which.split()[0]}s; showing the last "
            f"({which}); pick one with --episode N")
    unknown = r.check_trace(loaded, changes, str(trace))
    if unknown:
        say(f"btuf: warning: {trace} names {len(unknown)} node(s) not in {tree} ({r.few(unknown)}); "
            "was the tree edited after the run? They are left out.")
    caption = r.trace_caption(changes, tick)
    if which is not None:
        caption = f"{which}, {caption}"
    return r.states_at(changes, tick), caption
