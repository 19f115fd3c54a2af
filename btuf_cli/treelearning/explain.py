"""Explaining a demonstration's changes by skills: the segmentation.

A segment is a run of consecutive changes that one skill explains: its declared
``achieves`` covers every fact the run made true (``!F`` every fact it made false, or
``violates`` allows it), and its ``requires`` held when the run began. From each cut btuf
takes the longest run some skill explains (so a place's lowering, release and retreat are
one segment); among the skills that explain it, the one whose declared effects the segment
shows most completely (fewest declared ``achieves`` it did not make hold), then the
plugins' own order. Deterministic, and no candidate is simulated. Facts the
demonstration did not measure are not held against a skill. Pure Python.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from btuf_cli.analysis.factflow import literal

#: The most changes one segment may span: a place (lowering, release, retreat) spans three
#: or four, a flickering one a few more; the bound keeps a long demonstration's
#: segmentation linear in its changes instead of quadratic.
MAX_RUN = 64


@dataclass(frozen=True)
class Candidate:
    """A skill as learning sees it: its registry entry and declared facts."""

    entry: object
    requires: tuple
    achieves: tuple
    violates: tuple

    @property
    def name(self) -> str:
        return self.entry.name


@dataclass
class Segment:
    """Samples ``start``..``until`` (inclusive); its last change is at ``end``."""

    start: int
    end: int
    until: int
    before: frozenset  # the facts when it began
    after: frozenset   # the facts after its last change
    chosen: Candidate | None = None
    why: str = ""
    alternatives: list = field(default_factory=list)  # (skill name, why it also fits)
    refused: list = field(default_factory=list)  # (skill name, why not), for a segment nothing explains
    params: dict = field(default_factory=dict)
    taught: str | None = None  # the learned-skill file written for it (--teach-missing)

    @property
    def made_true(self) -> frozenset:
        return self.after - self.before

    @property
    def made_false(self) -> frozenset:
        return self.before - self.after


def candidates(registry, simulator: str) -> list[Candidate]:
    """The skills of the simulator, in the plugins' registration order."""
    from btuf_cli.running.facts import canonical

    found = []
    for entries in registry.entries["skills"].values():
        for entry in entries:
            if entry.works_with(simulator):
                found.append(Candidate(entry, *(tuple(canonical(registry, f) for f in getattr(entry, key))
                                                for key in ("requires", "achieves", "violates"))))
    return found


def judge(skill: Candidate, before: frozenset, after: frozenset, measured: frozenset) -> tuple[int | None, str]:
    """(how many declared effects the change does not show, why it fits) — or (None, why not)."""
    made_true, made_false = after - before, before - after
    achieves = [literal(f) for f in skill.achieves]
    makes_true = {f for f, want in achieves if want}
    makes_false = {f for f, want in achieves if not want}
    may_undo = makes_false | {literal(f)[0] for f in skill.violates}
    missing = sorted(made_true - makes_true)
    if missing:
        return None, f"does not achieve {', '.join(missing)}"
    undone = sorted(made_false - may_undo)
    if undone:
        return None, f"would not make {', '.join(undone)} false"
    for text in skill.requires:
        fact, want = literal(text)
        if fact in measured and (fact in before) != want:
            return None, f"requires {text}, which did not hold"
    unshown = len(makes_true - made_true) + len(makes_false - made_false)
    parts = [f"achieves {', '.join(sorted(made_true))}"] if made_true else []
    if made_false:
        parts.append(f"{'makes' if made_false <= makes_false else 'may make'} {', '.join(sorted(made_false))} false")
    held = [t for t in skill.requires if literal(t)[0] in measured]
    if held:
        parts.append(f"requires {', '.join(held)}, which held")
    return unshown, "; ".join(parts)


def _explained(skills, before, after, measured):
    """The skills that explain the change from ``before`` to ``after``, best first, with why."""
    fits = []
    for order, skill in enumerate(skills):
        unshown, why = judge(skill, before, after, measured)
        if unshown is not None:
            fits.append((unshown, order, skill, why))
    fits.sort(key=lambda f: (f[0], f[1]))
    return [(skill, why) for _u, _o, skill, why in fits]


def _closest(skills, before, after, measured) -> list[tuple[str, str]]:
    """Why each skill does not explain a change, those that achieve some of it first."""
    made = {(f, True) for f in after - before} | {(f, False) for f in before - after}
    ranked = sorted(enumerate(skills), key=lambda p: (not made & {literal(t) for t in p[1].achieves}, p[0]))
    return [(s.name, judge(s, before, after, measured)[1]) for _order, s in ranked]


def segment(samples, cuts, skills, measured: frozenset) -> list[Segment]:
    """Cut the demonstration into explained segments (``chosen`` None where no skill explains one)."""
    facts = [samples[0].facts] + [samples[c.index].facts for c in cuts]  # facts[k]: after the k-th change
    points = [0] + [c.index for c in cuts]
    out: list[Segment] = []
    i = 1
    while i <= len(cuts):
        before = facts[i - 1]
        start = out[-1].end if out else 0
        found = None
        for j in range(min(len(cuts), i + MAX_RUN - 1), i - 1, -1):
            if facts[j] != before:
                fits = _explained(skills, before, facts[j], measured)
                if fits:
                    found = (j, fits)
                    break
        if found is None and all(facts[j] == before for j in range(i, len(cuts) + 1)):
            break  # the changes left cancel out: they join the segment before
        if found is None:
            refused = _closest(skills, before, facts[i], measured)
            out.append(Segment(start, points[i], points[i], before, facts[i], refused=refused))
            i += 1
            continue
        j, fits = found
        (skill, why), others = fits[0], fits[1:]
        out.append(Segment(start, points[j], points[j], before, facts[j], skill, why, [(s.name, w) for s, w in others]))
        i = j + 1
    if out:
        out[-1].until = len(samples) - 1  # what follows the last change joins the last segment
    for a, b in zip(out, out[1:]):
        a.until = b.start
    return out
