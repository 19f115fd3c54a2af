"""What a person probably meant by a name btuf does not know."""

from __future__ import annotations


def closest(typed: str, names: list[str], limit: int = 3) -> list[str]:
    """Known names a person probably meant, best first: the same but for case, names that
    start with what was typed (``Grasp`` → GraspObjectWithGripper), names that contain it
    (``Object``), then names a few letters away (``Wiat`` → Wait; only close ones when
    a name already matched)."""
    import difflib

    lowered = typed.lower()
    same = [n for n in names if n.lower() == lowered]
    part = []
    if len(lowered) >= 3:
        part = sorted((n for n in names if lowered in n.lower() and n not in same),
                      key=lambda n: (not n.lower().startswith(lowered), len(n), n))
    near = difflib.get_close_matches(typed, names, n=limit, cutoff=0.75 if same or part else 0.5)
    return list(dict.fromkeys(same + part + near))[:limit]
