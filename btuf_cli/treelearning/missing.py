"""Skills for the segments no library skill explains (``btuf learn --teach-missing``):
each is taught from its segment as `btuf teach` would (a Cartesian DMP in the object's
frame), with its facts from the segment, into a learned-skill file in ./skills/.

- ``achieves``: the facts it made true; ``violates``: those it made false.
- ``requires``: the facts that held when it began, that it did not change, and that some
  skill of the library achieves (so that a tree can bring them about first): what the
  person relied on, as far as btuf can restore it.
The name says what it does: ``Taught`` and the facts it achieves.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

MAX_NAME = 100


def _name(seg, taken: set) -> str:
    made = sorted(seg.made_true) or [f"Not{f}" for f in sorted(seg.made_false)]
    base = ("Taught" + "".join(made))[:MAX_NAME]
    name, n = base, 2
    while name in taken:
        name, n = f"{base}{n}", n + 1
    return name


def teach(lesson, registry, folder: Path) -> list[tuple[Path, str, str]]:
    """(file, text, skill name) for every unexplained segment of the lesson."""
    from btuf_cli.learning import skillfile
    from btuf_cli.learning.teach import fit

    taken = set(registry.entries["skills"]) | set(registry.entries["conditions"])
    achievable = {t for s in lesson.skills for t in s.achieves}
    out = []
    for shown in lesson.shown:
        conditions = set(shown.demo.conditions)
        for seg in shown.segments:
            if seg.chosen is not None:
                continue
            name = _name(seg, taken)
            taken.add(name)
            held = [f for f in sorted(seg.before & seg.after) if f in achievable]
            held += [f"!{f}" for f in sorted(conditions - seg.before - seg.after) if f"!{f}" in achievable]
            part = replace(shown.demo, samples=shown.demo.samples[seg.start:seg.until + 1],
                           where=f"{shown.demo.where} {shown.samples[seg.start].t - shown.samples[0].t:.2f}–"
                                 f"{shown.samples[seg.until].t - shown.samples[0].t:.2f} s")
            doc = fit(name, [part], "object", "object",
                      description=f"Taught by btuf learn from {part.where}: "
                                  f"{', '.join(sorted(seg.made_true)) or 'no fact'} made true.",
                      requires=held, achieves=sorted(seg.made_true), violates=sorted(seg.made_false),
                      simulator=lesson.simulator)
            path = folder / f"{name}{skillfile.SUFFIX}"
            out.append((path, skillfile.dumps(doc), name))
    return out
