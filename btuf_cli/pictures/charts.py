"""Matplotlib as btuf's charts use it (the sweep's picture, `demo show`): headless, the
same SVG bytes for the same chart, and every text drawn as written.

File, tree and skill names are anyone's: with mathtext on, a ``$…$`` in one would be
parsed (and a malformed one raise), so it is off.
"""

from __future__ import annotations


def pyplot():
    """``matplotlib.pyplot``, set up for btuf's charts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    matplotlib.rcParams["svg.hashsalt"] = "btuf"
    matplotlib.rcParams["text.parse_math"] = False
    return plt


def image(fig, kind: str) -> bytes:
    """A figure's PNG or SVG bytes, the same for the same figure (no date, no software
    stamp); the figure is closed."""
    import io

    plt = pyplot()
    buffer = io.BytesIO()
    if kind == "svg":
        fig.savefig(buffer, format="svg", metadata={"Date": None})
    else:
        fig.savefig(buffer, format="png", dpi=100, metadata={"Software": None})
    plt.close(fig)
    return buffer.getvalue()
