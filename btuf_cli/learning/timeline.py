"""The facts timeline of a demonstration: at every sample, which of the simulator's
conditions hold (what learning segments a demonstration by).

In the file it is two optional fields: the header's ``conditions`` (the names the
simulator measured, sorted) and each sample's ``facts`` (those of them that held after
that tick). A demonstration without them has no timeline; one with ``conditions`` has a
``facts`` list in every sample. The optional header field ``world_facts`` says which of
them held in the world as it began, before the demonstration moved anything (a
teleoperated one starts with the arm already at home). Pure Python.
"""

from __future__ import annotations

import re

from btuf_cli.errors import BtufError

NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
#: The most conditions a timeline may measure (a simulator measures a few dozen): every
#: sample is checked against them, and `demo show` draws one row for each.
MAX_CONDITIONS = 256


def conditions_of(header: dict, where: str) -> tuple:
    """The header's ``conditions`` (empty: no timeline)."""
    names = header.get("conditions", [])
    if not isinstance(names, list) or not all(isinstance(n, str) and NAME.match(n) for n in names):
        raise BtufError(f"{where}: header.conditions must be a list of condition names")
    if len(names) > MAX_CONDITIONS:
        raise BtufError(f"{where}: header.conditions names {len(names)} conditions (at most {MAX_CONDITIONS})")
    if len(set(names)) != len(names):
        raise BtufError(f"{where}: header.conditions names a condition twice")
    return tuple(sorted(names))


def facts_of(row: dict, conditions: tuple, at: str):
    """A sample's ``facts`` as a frozenset, or None where the demonstration has no timeline."""
    if not conditions:
        if "facts" in row:
            raise BtufError(f"{at}: facts without header.conditions (which conditions were measured?)")
        return None
    return _names(row.get("facts"), conditions, f"{at}: facts",
                  f"{at}: a sample needs its facts: a list of the header's conditions that hold")


def _names(names, conditions: tuple, field: str, wrong: str) -> frozenset:
    """A list of some of ``conditions``, each named once, as a frozenset."""
    if not isinstance(names, list) or not all(isinstance(f, str) for f in names):
        raise BtufError(wrong)
    if len(names) > len(conditions):  # checked first: the list may be of any length
        raise BtufError(f"{field} names {len(names)} conditions; header.conditions lists {len(conditions)}")
    if len(set(names)) != len(names):
        raise BtufError(f"{field} names a condition twice")
    unknown = sorted(set(names) - set(conditions))
    if unknown:
        raise BtufError(f"{field} names {unknown[0]!r}, which header.conditions does not list")
    return frozenset(names)


def world_facts_of(header: dict, conditions: tuple, where: str):
    """The header's ``world_facts`` as a frozenset, or None where the file has none."""
    if "world_facts" not in header:
        return None
    if not conditions:
        raise BtufError(f"{where}: header.world_facts without header.conditions (which conditions were measured?)")
    return _names(header["world_facts"], conditions, f"{where}: header.world_facts",
                  f"{where}: header.world_facts must be a list of the header's conditions that held")


def holding(sim) -> list | None:
    """The simulator's conditions that hold now (sorted names), or None where it measures
    none: asked right after a reset or a restore, the world's start."""
    if measured(sim) is None:
        return None
    return sorted(sim.demo_sample().get("facts", []))


def measured(sim) -> list | None:
    """The conditions a simulator measures along a demonstration (``demo_conditions()``,
    optional), or None where it measures none."""
    offer = getattr(sim, "demo_conditions", None)
    return sorted(offer()) if callable(offer) else None


def rows(demo) -> list[tuple[str, list[tuple[float, float]]]]:
    """For a picture: per condition, the time spans (from, to) in which it held."""
    t0 = demo.samples[0].t
    out = []
    for name in demo.conditions:
        spans, since = [], None
        for s in demo.samples:
            if name in s.facts and since is None:
                since = s.t - t0
            elif name not in s.facts and since is not None:
                spans.append((since, s.t - t0))
                since = None
        if since is not None:
            spans.append((since, demo.samples[-1].t - t0))
        out.append((name, spans))
    return out
