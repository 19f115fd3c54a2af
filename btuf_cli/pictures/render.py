"""Pictures of trees in the thesis's notation (Table 2.1, Figure 3.8), optionally coloured
by a run's trace (the handout's Figure 1).

The DOT text is generated here, deterministically (the same tree and trace give the
same bytes); Graphviz's ``dot`` binary turns it into PNG, SVG or PDF by subprocess.
No Graphviz Python package is used and nothing heavy is imported, so the import is
cheap — but edit commands still import this module only when ``--render`` or
``BTUF_RENDER`` asks for a picture.

Notation:

* sequence: a box with →; fallback: a box with ?; parallel: a box with ⇒ and its
  success threshold; decorators: a hexagon with ◇ and their kind and options;
* actions: shaded boxes; conditions: white ovals with a trailing ?;
* every node's id in small grey type under its label;
* the guided scaffold (roles root, behaviour, goal, actions, idle, reset) in grey,
  thinner lines and smaller type than the user's own nodes;
* chained branches (orange) and attached branches (purple) inside labelled clusters;
* children left to right in tick order (``ordering=out``, helped by invisible clusters
  and checked against the layout, since dot 2.43 places clusters before plain siblings);
* trees much wider than deep are laid out left to right instead (children top to
  bottom) so they stay readable; there branches are marked by colour, not clusters.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Iterable, Iterator, Mapping, NamedTuple

from btuf_cli.errors import INTERNAL, BtufError
from btuf_cli.document import schema
from btuf_cli.document.model import STRUCTURAL_ROLES, Node, Tree
from btuf_cli.document.store import new_file_mode, read_text, temporary_beside

#: Output suffix → Graphviz output format (None: the DOT text itself, no binary needed).
FORMATS = {".dot": None, ".png": "png", ".svg": "svg", ".pdf": "pdf"}

STATUSES = ("SUCCESS", "FAILURE", "RUNNING", "INVALID")

#: Trees with at most this many leaves are always drawn top down (``--rankdir auto``).
SMALL_TREE_LEAVES = 12
#: PNGs are drawn at this resolution, lowered for big pictures so that no side
#: exceeds MAX_PNG_SIDE pixels (cairo's limit is 32767; viewers choke well before).
PNG_DPI = 96
MIN_PNG_DPI = 48
MAX_PNG_SIDE = 16000

FONT = "Helvetica"
SYMBOL = {"sequence": "→", "fallback": "?", "parallel": "⇒", "decorator": "◇"}

# Colours. Plain pictures: black user nodes, grey scaffold.
INK = "#212121"
QUIET = "#8a8a8a"
ID_INK = "#7a7a7a"
ACTION_FILL = "#d4d4d4"
QUIET_ACTION_FILL = "#ececec"
CLUSTER = {
    "chained": {"color": "#e07000", "bgcolor": "#fff6ec", "what": "chained"},
    "attached": {"color": "#7b3fa0", "bgcolor": "#f8f1fb", "what": "attached"},
}
#: Trace colours: (fill, line) per last status; None = never ticked.
STATUS_COLOUR = {
    "SUCCESS": ("#a5d6a7", "#2e7d32"),
    "FAILURE": ("#ef9a9a", "#c62828"),
    "RUNNING": ("#90caf9", "#1565c0"),
    "INVALID": ("#f5f5f5", "#9e9e9e"),  # ticked, then halted/reset: dashed outline
    None: ("#e0e0e0", "#b0b0b0"),
}


class Change(NamedTuple):
    tick: int
    time: float
    node: str
    old: str | None
    new: str
    message: str
    episode: tuple = ()  # ("run", n) or ("episode", n) in `btuf run --repeat/--episodes` traces, else ()
    check: str | None = None  # "goal": the final goal check after the run, not a tick of the tree


# --- formats -----------------------------------------------------------------


def output_format(path: Path | str) -> str | None:
    """The Graphviz format for an output path, from its suffix (None for DOT text)."""
    if str(path) == "-":
        return None
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        shown = f"{suffix!r}" if suffix else "no suffix"
        raise BtufError(f"{path}: cannot render to {shown}; use .png, .svg, .pdf or .dot (or -o - for DOT on stdout)")
    return FORMATS[suffix]


# --- traces ------------------------------------------------------------------


#: A status change's fields in a trace line (``btuf run --trace`` writes them).
TRACE_FIELDS = ("tick", "node", "new")
TRACE_OPTIONAL = ("time", "old", "message", "episode", "run", "check")


def read_trace(path: Path) -> list[Change]:
    """Parse a JSON Lines trace written by ``btuf run --trace``; every problem is one BtufError.

    Each line is one status change: ``tick``, ``time``, ``node``, ``old``, ``new``,
    ``message`` (and ``episode`` or ``run``, ``check``), each checked, another field refused.
    JSON objects without a ``node`` key (headers, summaries) are skipped. Lines end at a
    newline only: a message may hold any other line separator (U+2028, say).
    """
    text = read_text(Path(path), "trace", "write one with `btuf run --trace FILE`")
    changes: list[Change] = []
    for number, line in enumerate(text.split("\n"), 1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            item = schema.json_value(line, where)
        except BtufError as exc:
            raise BtufError(f"{exc}; a trace is JSON Lines from `btuf run --trace`") from None
        if not isinstance(item, dict):
            raise BtufError(f"{where}: expected a JSON object with tick, node, new")
        if "node" not in item:
            continue
        schema.fields(item, where, TRACE_FIELDS, TRACE_OPTIONAL)
        node, new, tick = item.get("node"), item.get("new"), item.get("tick")
        if not isinstance(node, str):
            raise BtufError(f"{where}: 'node' must be a node id string")
        if not isinstance(tick, int) or isinstance(tick, bool) or tick < 0:
            raise BtufError(f"{where}: 'tick' must be a non-negative integer")
        if new not in STATUSES:
            raise BtufError(f"{where}: 'new' must be one of {', '.join(STATUSES)}, not {schema.shown(new)}")
        old = item.get("old")
        if old is not None and old not in STATUSES:
            raise BtufError(f"{where}: 'old' must be one of {', '.join(STATUSES)}, not {schema.shown(old)}")
        time = item.get("time", 0.0)
        if not schema.is_number(time) or not math.isfinite(time) or time < 0:
            raise BtufError(f"{where}: 'time' must be a finite number of seconds, at least 0, not {schema.shown(time)}")
        message = schema.text(item.get("message", ""), f"{where}: message", none=True) or ""
        episode = next(((k, item[k]) for k in ("episode", "run") if k in item), ())
        if episode:
            schema.whole(episode[1], f"{where}: {episode[0]}")
        check = schema.text(item.get("check"), f"{where}: check", none=True)
        changes.append(Change(tick, float(time), node, old, new, message, episode, check))
    if not changes:
        raise BtufError(f"{path}: no status changes in this trace (expected JSON lines with tick, node, new)")
    return changes


def episodes(changes: list[Change]) -> list[tuple]:
    """The (run, episode) groups of a trace, in the order they first appear."""
    return list(dict.fromkeys(c.episode for c in changes))


def select_episode(changes: list[Change], number: int | None, where: str) -> tuple[list[Change], str | None]:
    """The changes of one episode of a multi-episode trace: ``number`` (the trace's
    ``episode`` value, or ``run`` where it has none), by default the last one."""
    groups = episodes(changes)
    if number is None:
        if len(groups) == 1:
            return changes, None
        chosen = groups[-1]
    else:
        matches = [g for g in groups if g and g[1] == number]
        if not matches:
            word = groups[-1][0] if groups and groups[-1] else "episode"
            shown = ", ".join(str(g[1]) for g in groups if g) or "none"
            raise BtufError(f"{where}: no {word} {number} in this trace ({word}s: {shown})")
        chosen = matches[-1]
    note = f"{chosen[0]} {chosen[1]}" if chosen else None
    return [c for c in changes if c.episode == chosen], note


def states_at(changes: Iterable[Change], tick: int | None = None) -> dict[str, Change]:
    """Each node's last change at or before ``tick`` (the whole trace when None)."""
    last: dict[str, Change] = {}
    for change in changes:
        if tick is not None and change.tick > tick:
            continue
        seen = last.get(change.node)
        if seen is None or change.tick >= seen.tick:
            last[change.node] = change
    return last


def check_trace(tree: Tree, changes: list[Change], where: str) -> list[str]:
    """Node ids the trace names that the tree lacks (sorted). All unknown → BtufError."""
    named = {c.node for c in changes}
    unknown = sorted(named - set(tree.nodes))
    if unknown and len(unknown) == len(named):
        raise BtufError(
            f"{where}: none of the trace's node ids ({few(unknown)}) is in this tree; is it the trace of another tree?"
        )
    return unknown


def few(ids: list[str], limit: int = 5) -> str:
    shown = ", ".join(ids[:limit])
    return shown + (f" and {len(ids) - limit} more" if len(ids) > limit else "")


# --- DOT ---------------------------------------------------------------------


_NEEDS_ESCAPE = re.compile(r'[&<>"\n\\]')
#: The most characters of one text a picture shows (a label, the parameters, a caption):
#: dot refuses an HTML label longer than 16384 bytes, and no picture shows more legibly.
MAX_SHOWN = 300


def shortened(text: object) -> str:
    """``text``, cut to MAX_SHOWN characters with an ellipsis when it is longer."""
    text = str(text)
    return text if len(text) <= MAX_SHOWN else text[:MAX_SHOWN - 1] + "…"


def _html(text: object) -> str:
    """Text inside an HTML-like label (shortened). A backslash is doubled: dot expands ``\\G``,
    ``\\N`` and the like even there (also when written as an entity)."""
    text = shortened(text)
    if not _NEEDS_ESCAPE.search(text):
        return text
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace("\\", "\\\\")
    return text.replace('"', "&quot;").replace("\n", " ")


def _quote(text: str) -> str:
    """A quoted DOT string (ids, tooltips, the graph's name). ``&`` is written as
    ``&amp;``: dot copies what looks like an entity (``&nosuch;``) into SVG unchanged,
    which would make the SVG ill-formed XML."""
    text = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", " ").replace("&", "&amp;")
    return '"' + text + '"'


def _value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    text = str(value)
    return text if len(text) <= 24 else text[:23] + "…"


def _options(params: Mapping) -> str:
    return " ".join(f"{k}={_value(params[k])}" for k in sorted(params))


def _title(node: Node) -> tuple[str, str]:
    """(main line, small detail line) of a node, without its id."""
    if node.kind == "decorator":
        return f"◇ {node.name}", " ".join(x for x in (node.label or "", _options(node.params)) if x)
    if node.kind in SYMBOL:
        head = SYMBOL[node.kind]
        if node.kind == "parallel":
            policy = node.policy if node.policy is not None else "all"
            head += f" ≥{policy}" if isinstance(policy, int) else f" {policy}"
        text = node.label or node.name
        # A chained branch's fallback is named after its condition, shown right under it.
        if text and text != node.kind and node.role != "chained":
            head += f" {text}"
        detail = ""
        if node.memory is not None and node.memory != (node.kind == "sequence"):
            detail = "memory" if node.memory else "reactive"
        return head, detail
    name = node.shown_name
    if node.label:
        name += f" ({node.label})"
    return name, _options(node.params)


def _branch_title(node: Node) -> str:
    if node.role == "attached":
        return f"attached: {node.label or node.name}" + (f" (from {node.source})" if node.source else "")
    return "chained"


def _node_line(node: Node, quiet: bool, state: Change | None, traced: bool, group: str | None, header: bool) -> str:
    """One node statement. ``group``: the chained/attached branch it is drawn in without
    clusters (outline in the branch's colour); ``header``: it heads that branch."""
    head, detail = _title(node)
    big = 10 if quiet else 12
    label = ""
    if header:
        text = "attached" + (f" from {node.source}" if node.source else "") if node.role == "attached" else "chained"
        label = f'<FONT POINT-SIZE="8" COLOR="{CLUSTER[node.role]["color"]}">{_html(text)}</FONT><BR/>'
    if node.kind in ("sequence", "fallback", "parallel", "decorator"):
        symbol, _, rest = head.partition(" ")
        label += f'<B><FONT POINT-SIZE="{big + 4}">{_html(symbol)}</FONT></B>'
        if rest:
            label += f' <FONT POINT-SIZE="{big}">{_html(rest)}</FONT>'
    else:
        label += f'<FONT POINT-SIZE="{big}">{_html(head)}</FONT>'
    if detail:
        label += f'<BR/><FONT POINT-SIZE="{big - 3}">{_html(detail)}</FONT>'
    label += f'<BR/><FONT POINT-SIZE="8" COLOR="{ID_INK}">{_html(node.id)}</FONT>'

    ink = QUIET if quiet else INK
    attrs = []
    style = []
    if node.kind == "condition":
        attrs.append("shape=ellipse")
        fill = "#ffffff"
    elif node.kind == "action":
        attrs.append("shape=box")
        fill = QUIET_ACTION_FILL if quiet else ACTION_FILL
    elif node.kind == "decorator":
        attrs.append("shape=hexagon")
        fill = "#ffffff"
    else:
        attrs.append("shape=box")
        fill = "#ffffff"
    width = 0.8 if quiet else 1.0
    if traced:
        status = state.new if state else None
        fill, ink = STATUS_COLOUR[status]
        if status == "INVALID":
            style.append("dashed")
        if state is not None and state.check == "goal":
            width = 1.8
            attrs.append("peripheries=2")  # the goal checked once more after the run
            tip = f"goal check after the run (tick {state.tick}): {'holds' if status == 'SUCCESS' else 'does not hold'}"
            if state.message:
                tip += f": {state.message}"
        elif state is not None:
            width = 1.8
            tip = f"{status} at tick {state.tick} (t={state.time:g} s)"
            if state.message:
                tip += f": {state.message}"
        else:
            tip = "never ticked"
        attrs.append(f"tooltip={_quote(shortened(tip))}")
    if group is not None:
        ink = CLUSTER[group]["color"]
        width = max(width, 1.6)
    if fill != "#ffffff":
        style.append("filled")
        attrs.append(f'fillcolor="{fill}"')
    if style:
        attrs.append(f'style="{",".join(style)}"')
    attrs.append(f'color="{ink}"')
    if quiet:
        attrs.append(f'fontcolor="{QUIET}"')
    if width != 1.0:
        attrs.append(f"penwidth={width:g}")
    return f'{_quote(node.id)} [label=<{label}> {" ".join(attrs)}];'


def leaf_count(tree: Tree) -> int:
    return sum(1 for node in tree.nodes.values() if not node.children)


def _width(node: Node) -> float:
    """A rough width of a node's picture in inches (12 pt Helvetica ≈ 0.09 in a character)."""
    head, detail = _title(node)
    return 0.3 + 0.09 * max(len(head), 0.75 * len(detail), len(node.id) * 0.7)


def auto_rankdir(tree: Tree) -> str:
    """TB (the thesis's top-down pictures) unless the tree is so wide for its depth that
    left to right gives a picture much closer to a screen's shape (≈ 1.6:1)."""
    leaves = sum(1 for node in tree.nodes.values() if not node.children)
    if leaves <= SMALL_TREE_LEAVES:
        return "TB"
    levels: dict[int, float] = {}
    tb_wide = 0.0
    for node, depth in tree.walk():
        width = _width(node)
        levels[depth] = max(levels.get(depth, 0.0), width)
        if not node.children:
            tb_wide += width + 0.18
    tb_high = len(levels) * 0.85
    lr_wide = sum(w + 0.45 for w in levels.values())
    lr_high = leaves * 0.52

    def misfit(wide: float, high: float) -> float:
        return abs(math.log(wide / high / 1.6))

    return "LR" if misfit(lr_wide, lr_high) < misfit(tb_wide, tb_high) else "TB"


def to_dot(
    tree: Tree,
    states: Mapping[str, Change] | None = None,
    caption: str | None = None,
    rankdir: str = "auto",
    wrap: str = "siblings",
) -> str:
    """The DOT text of a picture of ``tree``; with ``states`` (node id → last change)
    every node is coloured by its last status. Deterministic: the same tree and
    states give the same text, byte for byte.

    ``wrap`` says which plain nodes get an invisible cluster so that dot keeps tick
    order next to the branch clusters: ``siblings`` (those of a branch; the nicer
    layout) or ``ancestors`` (also those of every subtree holding a branch; for the
    rare trees where dot still swaps siblings — ``render_to_file`` checks and retries)."""
    return "".join(dot_lines(tree, states, caption, _rankdir(tree, rankdir), wrap))


def checked_rankdir(rankdir: str) -> str:
    """``--rankdir`` in capitals: TB, LR or AUTO (anything else is a BtufError)."""
    if rankdir.upper() not in ("TB", "LR", "AUTO"):
        raise BtufError(f"--rankdir must be TB, LR or auto, not {rankdir!r}")
    return rankdir.upper()


def _rankdir(tree: Tree, rankdir: str) -> str:
    rankdir = checked_rankdir(rankdir)
    return auto_rankdir(tree) if rankdir == "AUTO" else rankdir


def has_clusters(tree: Tree, rankdir: str) -> bool:
    """Whether the picture draws branch clusters (top-down pictures of adapted trees)."""
    return rankdir == "TB" and any(node.role in CLUSTER for node in tree.nodes.values())


def dot_lines(
    tree: Tree,
    states: Mapping[str, Change] | None,
    caption: str | None,
    rankdir: str,
    wrap: str = "siblings",
) -> Iterator[str]:
    """``to_dot``'s text line by line (each with its newline), for a dot that reads it
    while the rest is made; ``rankdir`` is TB or LR."""
    traced = states is not None
    states = states or {}
    # Graphviz 2.43 does not keep ordering=out inside clusters laid out left to right, so
    # LR pictures mark branches by colour (outlines, edges, a header) instead of clusters.
    clusters = rankdir == "TB"
    title = f"{tree.name} ({tree.structure})" + (f" · {caption}" if caption else "")
    lr = rankdir == "LR"
    yield f"digraph {_quote(shortened(tree.name))} {{\n"
    yield (
        f"  graph [rankdir={rankdir} ordering=out nodesep={0.1 if lr else 0.18} ranksep={0.45 if lr else 0.32} "
        f'fontname="{FONT}" fontsize=11 labelloc=t labeljust=l label=<{_html(title)}> charset="UTF-8" pad=0.15];\n'
    )
    yield f'  node [fontname="{FONT}" fontsize=11 margin="0.10,0.03" height=0.3];\n'
    yield '  edge [color="#616161" arrowhead=none penwidth=0.9];\n'

    order = list(tree.walk())
    parents = tree.parents()
    group: dict[str, str | None] = {}  # node id → role of the innermost branch it is in
    for node, _ in order:
        group[node.id] = node.role if node.role in CLUSTER else group.get(parents.get(node.id, ""))

    # dot places clusters before plain siblings whatever ordering=out says; giving the
    # siblings of a branch invisible clusters of their own keeps tick order.
    wrapped: set[str] = set()
    if clusters:
        holds: dict[str, bool] = {}  # node id → its subtree holds a branch cluster
        for node, _ in reversed(order):
            holds[node.id] = node.role in CLUSTER or (wrap == "ancestors" and any(holds[c] for c in node.children))
        for node, _ in order:
            if any(holds[c] for c in node.children):
                wrapped.update(c for c in node.children if tree.nodes[c].role not in CLUSTER)

    # Nodes, nested in their clusters (iteratively: chained branches nest deep).
    stack: list[tuple[str, str]] = [("node", tree.root)]
    depth = 1
    while stack:
        what, node_id = stack.pop()
        if what == "close":
            depth -= 1
            yield "  " * depth + "}\n"
            continue
        node = tree.nodes[node_id]
        branch = CLUSTER.get(node.role or "")
        if clusters and branch is not None:
            yield "  " * depth + f"subgraph {_quote('cluster_' + node.id)} {{\n"
            depth += 1
            yield (
                "  " * depth + f'graph [label=<<FONT POINT-SIZE="9">{_html(_branch_title(node))}</FONT>> '
                f'style="rounded,filled" color="{branch["color"]}" pencolor="{branch["color"]}" '
                f'fontcolor="{branch["color"]}" '
                f'fillcolor="{branch["bgcolor"]}" penwidth=1.2 peripheries=1 labeljust=l margin=6];\n'
            )
            stack.append(("close", node_id))
        elif node_id in wrapped:
            yield "  " * depth + f"subgraph {_quote('cluster_' + node.id)} {{\n"
            depth += 1
            yield "  " * depth + 'graph [label="" peripheries=0 margin=0];\n'
            stack.append(("close", node_id))
        line = _node_line(
            node,
            node.role in STRUCTURAL_ROLES,
            states.get(node.id),
            traced,
            None if clusters else group[node.id],
            not clusters and branch is not None,
        )
        yield "  " * depth + line + "\n"
        stack.extend(("node", c) for c in reversed(node.children))

    # Edges in tick order: ordering=out keeps each node's children in this order.
    for node, _ in order:
        for child_id in node.children:
            attrs = []
            state = states.get(child_id) if traced else None
            if state is not None and state.new != "INVALID":
                attrs += [f'color="{STATUS_COLOUR[state.new][1]}"', "penwidth=2"]
            elif not clusters and group[child_id] is not None:
                attrs += [f'color="{CLUSTER[group[child_id]]["color"]}"', "penwidth=1.4"]
            text = f" [{' '.join(attrs)}]" if attrs else ""
            yield f"  {_quote(node.id)} -> {_quote(child_id)}{text};\n"
    yield "}\n"


def trace_caption(changes: list[Change], tick: int | None) -> str:
    last = max(c.tick for c in changes)
    if tick is None:
        caption = f"after tick {last} (end of run)"
    else:
        shown = [c for c in changes if c.tick <= tick]
        time = max((c.time for c in shown), default=0.0)
        caption = f"tick {tick} of {last} (t={time:g} s)"
    checked = {c.node: c.new for c in changes if c.check == "goal" and (tick is None or c.tick <= tick)}
    if checked:
        caption += "; goal check: " + ", ".join(
            f"{node} {'holds' if new == 'SUCCESS' else 'does not hold'}" for node, new in checked.items())
    return caption


# --- output ------------------------------------------------------------------


def find_dot() -> str:
    from btuf_cli.children import which

    dot = which("dot")  # never ./dot, whatever PATH holds
    if dot is None:
        raise BtufError(
            "Graphviz's `dot` is not on PATH, and .png/.svg/.pdf need it: install Graphviz "
            "(Debian/Ubuntu: `apt-get install graphviz`; macOS: `brew install graphviz`), "
            "or render to .dot, which needs no binary"
        )
    return dot


def _png_dpi(dot: str, text: str) -> int:
    """A resolution that keeps the PNG's longest side under MAX_PNG_SIDE pixels.

    Measured from the layout's bounding box (``dot -Tplain``'s first line, inches); huge
    trees get a lower dpi rather than cairo's silent shrink-to-fit, and below MIN_PNG_DPI
    we stop shrinking (use .svg or .pdf for those: they zoom without loss)."""
    result = subprocess.run([dot, "-Tplain"], input=text.encode("utf-8"), capture_output=True)
    if result.returncode != 0:
        _dot_failed(result)
    first = result.stdout.split(b"\n", 1)[0].split()
    try:
        scale, width, height = float(first[1]), float(first[2]), float(first[3])
    except (IndexError, ValueError):
        return PNG_DPI
    side = max(width, height) * scale
    if side * PNG_DPI <= MAX_PNG_SIDE:
        return PNG_DPI
    return max(MIN_PNG_DPI, int(MAX_PNG_SIDE / side))


def _dot_failed(result, path: Path | None = None) -> None:
    """dot's failure as one line: a picture it could not write (a full disk: Graphviz says
    ``gvwrite_no_z problem``) is the user's to fix (exit 2), anything else btuf's (exit 3)."""
    message = result.stderr.decode("utf-8", "replace").strip().splitlines()
    if path is not None and any("gvwrite" in line for line in message):
        import errno

        try:
            full = os.statvfs(path.parent).f_bavail == 0
        except OSError:
            full = False
        reason = os.strerror(errno.ENOSPC) if full else "Graphviz's dot could not write it"
        raise BtufError(f"{path.parent}: cannot write {path.name}: {reason}")
    detail = next((line for line in message if "rror" in line), message[-1] if message else "no message")
    how = f"killed by signal {-result.returncode}" if result.returncode < 0 else f"exit {result.returncode}"
    raise BtufError(f"Graphviz's dot failed ({how}): {detail.strip()}", code=INTERNAL)


def _png_job(dot_text: Iterable[str], path: Path, plain: bool) -> tuple["_DotJob", Iterable[str]]:
    """A dot for a PNG: its resolution depends on the finished layout's size."""
    text = "".join(dot_text)
    # Small trees cannot get near MAX_PNG_SIDE; only big ones pay for a second layout.
    dpi = _png_dpi(find_dot(), text) if text.count("\n") > 200 else PNG_DPI
    if dpi < PNG_DPI:
        print(
            f"btuf: note: {path}: a big tree, so the PNG is drawn at {dpi} dpi instead of {PNG_DPI}; "
            ".svg and .pdf keep every detail at any zoom",
            file=sys.stderr,
        )
    return _DotJob("png", path, plain, dpi), (text,)


class _DotJob:
    """One running ``dot`` drawing into a temporary file beside ``path``, atomically
    put in place (temp file + rename); with ``plain`` the same layout also comes back
    as ``-Tplain`` text.

    dot is started before its input exists and reads the DOT text as it is made
    (``dot_lines``), so its start-up and parsing run beside btuf's work on another core.
    Its warnings go to a file, not a pipe, so it never blocks on them while btuf still
    writes; it writes its output only once it has read everything, so reading stdout
    afterwards is safe."""

    def __init__(self, fmt: str, path: Path, plain: bool = False, dpi: int | None = None):
        import tempfile

        dot = find_dot()
        fd, self.tmp = temporary_beside(path)
        os.close(fd)
        self.path, self.plain = path, plain
        args = [dot, f"-T{fmt}"] + ([f"-Gdpi={dpi}"] if dpi else []) + ["-o", self.tmp]
        if plain:
            args.append("-Tplain")  # no -o: to stdout
        self.errors = tempfile.TemporaryFile()
        try:
            self.proc = subprocess.Popen(
                args, stdin=subprocess.PIPE, stdout=subprocess.PIPE if plain else subprocess.DEVNULL, stderr=self.errors
            )
        except OSError as exc:
            self.proc = None
            self.close()
            raise BtufError(f"cannot run Graphviz's dot ({dot}): {exc.strerror}", code=INTERNAL) from None

    def feed(self, dot_text: Iterable[str]) -> None:
        """Hand dot the whole DOT text; it lays the picture out meanwhile."""
        try:
            for piece in dot_text:
                self.proc.stdin.write(piece.encode("utf-8"))
            self.proc.stdin.close()
        except BrokenPipeError:  # dot stopped reading (bad input): its exit says why
            pass

    def finish(self) -> str | None:
        """Wait for dot and put the picture in place; the -Tplain text if asked."""
        try:
            out = self.proc.stdout.read() if self.plain else b""
            code = self.proc.wait()
            self.errors.seek(0)
            result = subprocess.CompletedProcess(self.proc.args, code, out, self.errors.read())
            if code != 0 or os.path.getsize(self.tmp) == 0:
                _dot_failed(result, self.path)
            os.chmod(self.tmp, new_file_mode())
            os.replace(self.tmp, self.path)
            return out.decode("utf-8", "replace") if self.plain else None
        finally:
            self.close()

    def close(self) -> None:
        """Stop dot if it still runs and remove the temporary files (again: a no-op)."""
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            for stream in (self.proc.stdin, self.proc.stdout):
                if stream is not None:
                    with contextlib.suppress(OSError):
                        stream.close()
        self.errors.close()
        with contextlib.suppress(OSError):
            os.unlink(self.tmp)


def order_violations(tree: Tree, plain: str, rankdir: str) -> list[str]:
    """Ids of nodes whose children a ``dot -Tplain`` layout does not show in tick order
    (left to right; top to bottom when laid out LR)."""
    pos: dict[str, tuple[float, float]] = {}
    for line in plain.splitlines():
        if line.startswith("node "):
            parts = line.split(None, 4)
            pos[parts[1].strip('"')] = (float(parts[2]), float(parts[3]))
    key = (lambda c: -pos[c][1]) if rankdir == "LR" else (lambda c: pos[c][0])
    bad = []
    for node, _ in tree.walk():
        if len(node.children) > 1 and all(c in pos for c in node.children):
            if sorted(node.children, key=key) != list(node.children):
                bad.append(node.id)
    return bad


def render_to_file(
    tree: Tree,
    path: Path,
    *,
    states: Mapping[str, Change] | None = None,
    caption: str | None = None,
    rankdir: str = "auto",
) -> None:
    """Write a picture of ``tree`` to ``path``; the format comes from the suffix.

    ``-`` writes the DOT text to stdout. Used by ``btuf render`` (through ``Drawing``)
    and, after every edit, by ``--render PATH`` / ``BTUF_RENDER``."""
    with Drawing(path) as drawing:
        drawing.start(tree, states=states, caption=caption, rankdir=rankdir)
        drawing.finish()


class Drawing:
    """A picture on its way to ``path``: begun (``Drawing(path)``) before its tree is
    read, started (``start``: dot is handed the DOT text and lays it out) and finished
    (``finish``: waited for, checked and put in place).

    For .svg and .pdf, dot is started at once, so that its own start-up (about 8 ms)
    runs while btuf reads the tree; a .png's resolution depends on the tree's size, so
    its dot starts in ``start``. Use it as a context manager: leaving it unfinished
    stops dot and removes its files."""

    def __init__(self, path: Path | str):
        self.path = Path(path)
        self.format = output_format(self.path)
        if str(self.path) != "-" and not self.path.parent.is_dir():
            raise BtufError(f"{self.path.parent}: no such folder")
        if self.path.is_dir():
            raise BtufError(f"{self.path}: is a folder; name the picture file to write")
        self._job = _DotJob(self.format, self.path) if self.format in ("svg", "pdf") else None
        self._again = None  # the DOT text to draw again with if dot swaps siblings (see finish)

    def __enter__(self) -> "Drawing":
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    def close(self) -> None:
        if self._job is not None:
            self._job.close()
            self._job = None

    def start(
        self,
        tree: Tree,
        *,
        states: Mapping[str, Change] | None = None,
        caption: str | None = None,
        rankdir: str = "auto",
    ) -> None:
        rankdir = _rankdir(tree, rankdir)
        if self.format is None:
            text = to_dot(tree, states, caption, rankdir)
            if str(self.path) == "-":
                sys.stdout.write(text)
                sys.stdout.flush()
            else:
                from btuf_cli.document.store import write_atomic

                write_atomic(self.path, text)
            return
        lines = dot_lines(tree, states, caption, rankdir)
        # dot may still swap siblings next to clusters; the same layout's -Tplain tells,
        # and the rare tree that needs it is drawn again with more invisible clusters.
        check = has_clusters(tree, rankdir)
        if check:
            self._again = (tree, rankdir, lambda: dot_lines(tree, states, caption, rankdir, wrap="ancestors"))
        if self._job is not None and check:
            self.close()  # started without -Tplain, which the check needs
        if self._job is None:
            self._job, lines = self._dot(lines, plain=check)
        self._job.feed(lines)

    def finish(self) -> None:
        """Wait for dot and put the picture in place (drawn again if dot swapped siblings)."""
        if self._job is None:
            return  # a .dot file or stdout: written by start
        job, self._job = self._job, None
        plain = job.finish()
        if self._again is not None:
            tree, rankdir, again = self._again
            self._again = None
            if order_violations(tree, plain, rankdir):
                self._job, lines = self._dot(again(), plain=False)
                self._job.feed(lines)
                self.finish()

    def _dot(self, lines: Iterable[str], plain: bool) -> tuple[_DotJob, Iterable[str]]:
        if self.format == "png":
            return _png_job(lines, self.path, plain)
        return _DotJob(self.format, self.path, plain), lines
