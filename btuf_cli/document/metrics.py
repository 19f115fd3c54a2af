"""The thesis's objective metrics that a tool can know (4.1.2): TBTN, AC, RC."""

from __future__ import annotations

from collections import Counter

from btuf_cli.document.model import KINDS, Tree


def metrics(tree: Tree, entries: list[dict], scene: str | None = None) -> dict:
    """TBTN total nodes; AC actions taken (edits, undos, redos, loading a saved tree with
    ``new --from``, as the thesis counted loads, and learning one from demonstrations); RC runs in the log (one per `btuf run`,
    however many ``--repeat`` runs or episodes it made; with ``scene``, those on that scene
    only), and of them ``goal_held`` those after which the goal held (in every run or
    episode of the command)."""
    kinds = Counter(node.kind for node in tree.nodes.values())
    runs = [e for e in entries if e.get("op") == "run" and (scene is None or e.get("scene") == scene)]
    return {
        "tbtn": len(tree.nodes),
        "ac": sum(1 for e in entries if e.get("op") in ("edit", "undo", "redo") or (e.get("op") == "new" and ("from" in e or "demos" in e))),
        "rc": len(runs),
        "goal_held": sum(1 for e in runs if e.get("goal_met") is True),
        "depth": tree.depth(),
        "kinds": {kind: kinds.get(kind, 0) for kind in KINDS},
    }
