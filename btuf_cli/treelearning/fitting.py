"""Fitting a skill's parameters to the segment it explains, where the skill declares how a
parameter shows in a demonstration (``Param.shown``, btuf_cli.api 1.1)."""

from __future__ import annotations

from btuf_cli.api import Shown
from btuf_cli.errors import BtufError
from btuf_cli.text import say


def _function(reference):
    """A callable, or a ``"module:function"`` reference imported now (only while learning)."""
    if callable(reference):
        return reference
    import importlib

    module, _, attr = reference.partition(":")
    found = importlib.import_module(module)
    for part in attr.split("."):
        found = getattr(found, part)
    return found


def fitted(registry, skill, samples, seg, bodies) -> dict:
    """The parameters the segment shows, checked as an edit's ``--param`` would be; one a
    plugin's function cannot give is left at its default, with a warning."""
    record = skill.entry.record
    out = {}
    for param in getattr(record, "params", ()):
        if param.shown is None:
            continue
        try:
            value = _function(param.shown)(Shown(samples, seg.start, seg.end, bodies, skill.name))
            if value is None or value == param.default:
                continue
            out.update(registry.check_params(skill.entry, {param.name: value}))
        except Exception as exc:  # a plugin's function: its bug must not stop learning
            detail = exc if isinstance(exc, BtufError) else f"{type(exc).__name__}: {exc}"
            say(f"btuf: warning: {skill.name}'s parameter {param.name} could not be fitted ({detail}); "
                f"it keeps its default")
    return out
