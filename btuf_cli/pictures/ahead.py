"""Drawing ahead: ``btuf render TREE -o FILE`` hands Graphviz the tree before Typer loads.

Loading Typer and btuf's commands is most of what a ``btuf render`` costs on top of
Graphviz (50-80 ms), and dot needs only the tree and the output file. So for the plain
form of the command line (the tree and ``-o``/``--output``, nothing else), the console
entry point (__main__.py) begins the picture first: dot lays it out on another core
while the rest of btuf loads. The render command then checks that the command line,
as parsed for real, is the one guessed, and only finishes that picture; otherwise it
throws it away and draws as usual. A wrong guess or any failure here costs time,
never a different result: the command itself reports every problem.
"""

from __future__ import annotations

from pathlib import Path

#: The picture begun ahead: (tree argument, output argument, Drawing).
_begun: tuple | None = None


def plain_render_line(argv: list[str]) -> tuple[str, str] | None:
    """(TREE, OUTPUT) of ``render TREE -o OUTPUT`` (any order, ``--output`` too), else None."""
    if argv[:1] != ["render"]:
        return None
    tree = output = None
    words = iter(argv[1:])
    for word in words:
        if word in ("-o", "--output") and output is None:
            output = next(words, None)
        elif word.startswith("-") or tree is not None:
            return None  # any other option or word: leave it all to the command
        else:
            tree = word
    if tree is None or not output or output == "-":
        return None
    return tree, output


def begin(argv: list[str]) -> None:
    """Start drawing the picture that ``argv`` most likely asks for (see the module's text)."""
    global _begun
    line = plain_render_line(argv)
    if line is None:
        return
    from btuf_cli.pictures import render
    from btuf_cli.document import store

    if render.FORMATS.get(Path(line[1]).suffix.lower()) is None:
        return  # DOT text (or a suffix the command will refuse): no dot to start early
    drawing = None
    try:
        drawing = render.Drawing(line[1])
        drawing.start(store.load(Path(line[0])))
    except Exception:  # the render command meets the same problem and says what it is
        if drawing is not None:
            drawing.close()
        return
    _begun = (line[0], line[1], drawing)


def take(tree: Path, output: str):
    """The Drawing begun ahead for exactly this tree and output (once), else None; any
    other one begun is thrown away."""
    global _begun
    begun, _begun = _begun, None
    if begun is None:
        return None
    if Path(begun[0]) == tree and begun[1] == output:
        return begun[2]
    begun[2].close()
    return None


def cancel() -> None:
    """Throw away a picture begun ahead that no command took (a usage error, say)."""
    global _begun
    if _begun is not None:
        _begun[2].close()
        _begun = None
