"""The demonstration file: JSON Lines, one header line and then one line per sample.

An open format, so that demonstrations recorded elsewhere (a real robot, a haptic
device) can be converted to it. The README's "Teaching a skill by demonstration"
documents every field. Pure Python: reading a demonstration imports nothing heavy.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from btuf_cli.document import schema
from btuf_cli.document.store import read_input
from btuf_cli.errors import BtufError
from btuf_cli.learning import timeline

FORMAT = "btuf-demo"
VERSION = 1
MIN_SAMPLES = 10  # a movement primitive needs a few samples per basis function


@dataclass(frozen=True)
class Sample:
    """One tick: time (s), the end effector's position (m, world) and orientation
    (quaternion x, y, z, w), the gripper's opening (m between the fingers), the joints (rad)."""

    t: float
    position: tuple
    orientation: tuple
    gripper: float
    joints: tuple = ()
    facts: frozenset | None = None  # the conditions that held (timeline.py); None: no timeline


@dataclass(frozen=True)
class Demo:
    where: str
    header: dict
    samples: tuple
    sha256: str = ""
    bodies: dict = field(default_factory=dict)  # name → {"position": [...], "orientation": [...]} at the start
    conditions: tuple = ()  # the conditions measured at every sample (timeline.py); empty: none
    world_facts: frozenset | None = None  # those that held as the world began (timeline.py); None: not said
    vary: dict = field(default_factory=dict)  # scene field → the value it was set to (``--vary``); empty: none


HEADER = ("format", "version")
HEADER_OPTIONAL = ("simulator", "scene", "seed", "bodies", "source", "conditions", "world_facts", "vary")
SAMPLE = ("t", "position", "orientation")
SAMPLE_OPTIONAL = ("gripper", "joints", "facts")
POSE = ("position", "orientation")
VARIED = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*\Z")  # a scene field's path
MAX_VARIED = 64  # scene fields set at once (a scene has a few dozen)


def _unit(q: tuple, at: str) -> tuple:
    n = math.sqrt(sum(v * v for v in q))
    if not 0.9 < n < 1.1:
        raise BtufError(f"{at}: no unit quaternion (norm {n:.3g})")
    return tuple(v / n for v in q)


def _pose(value, at: str) -> dict:
    schema.fields(value, at, POSE)
    return {"position": list(schema.numbers(value["position"], f"{at}.position", 3)),
            "orientation": list(_unit(schema.numbers(value["orientation"], f"{at}.orientation", 4),
                                      f"{at}.orientation"))}


def _header(item, where: str, number: int) -> dict:
    """The header line's fields, checked; the bodies' poses (orientations made unit)."""
    if not isinstance(item, dict) or item.get("format") != FORMAT:
        raise BtufError(f"{where}: line 1 must be the header {{\"format\": \"{FORMAT}\", ...}}")
    version = item.get("version")
    if version != VERSION or isinstance(version, bool):
        raise BtufError(f"{where}: demonstration format version {schema.shown(version)} (this btuf reads {VERSION})")
    at = f"{where} line {number}"
    schema.fields(item, at, HEADER, HEADER_OPTIONAL)
    for key in ("simulator", "scene", "source"):
        if key in item:
            schema.text(item[key], f"{at}: {key}")
    if "seed" in item:
        schema.whole(item["seed"], f"{at}: seed", None)
    bodies = item.get("bodies", {})
    if not isinstance(bodies, dict):
        raise BtufError(f"{at}: bodies: {schema.shown(bodies)} is not a table of body poses")
    return {name: _pose(pose, f"{at}: bodies.{schema.said(name)}") for name, pose in sorted(bodies.items())}


def _vary(value, at: str) -> dict:
    """The header's ``vary``: the scene fields the world was varied by, {path: number}."""
    if not isinstance(value, dict) or len(value) > MAX_VARIED:
        raise BtufError(f"{at}: vary must be a table of at most {MAX_VARIED} scene fields and their values")
    for path in value:
        if not VARIED.match(path):
            raise BtufError(f"{at}: vary: {schema.shown(path)} is no scene field's path")
    return {path: schema.number(number, f"{at}: vary.{path}") for path, number in value.items()}


def _sample(row, at: str, conditions: tuple) -> Sample:
    """One sample's fields, checked; its facts among the header's ``conditions`` (timeline.py)."""
    schema.fields(row, at, SAMPLE, SAMPLE_OPTIONAL)
    return Sample(
        t=schema.number(row["t"], f"{at}: t"),
        position=schema.numbers(row["position"], f"{at}: position", 3),
        orientation=_unit(schema.numbers(row["orientation"], f"{at}: orientation", 4), f"{at}: orientation"),
        gripper=schema.number(row.get("gripper", 0.0), f"{at}: gripper"),
        joints=schema.numbers(row.get("joints", []), f"{at}: joints"),
        facts=timeline.facts_of(row, conditions, at),
    )


def parse(data: bytes, where: str) -> Demo:
    """A demonstration from the file's bytes; BtufError naming the line and the field for
    anything wrong."""
    if not data.strip():
        raise BtufError(f"{where}: the demonstration is empty")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise BtufError(f"{where}: not a UTF-8 text file (a demonstration is JSON Lines)") from None
    lines = text.split("\n")
    truncated = not text.endswith("\n")
    rows = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rows.append((number, schema.json_value(line, f"{where} line {number}")))
        except BtufError:
            if number == len(lines) and truncated:
                raise BtufError(f"{where}: truncated (the last line is incomplete)") from None
            raise
    number, header = rows[0]
    bodies = _header(header, where, number)
    conditions = timeline.conditions_of(header, where)
    world_facts = timeline.world_facts_of(header, conditions, where)
    vary = _vary(header.get("vary", {}), f"{where} line {number}")
    samples = []
    for number, row in rows[1:]:
        at = f"{where} line {number}"
        sample = _sample(row, at, conditions)
        if samples and sample.t <= samples[-1].t:
            raise BtufError(f"{at}: t: time does not increase (t = {sample.t:g} after {samples[-1].t:g})")
        samples.append(sample)
    if len(samples) < MIN_SAMPLES:
        raise BtufError(f"{where}: too few samples ({len(samples)}; a demonstration needs at least {MIN_SAMPLES})")
    return Demo(where, header, tuple(samples), hashlib.sha256(data).hexdigest(), bodies, conditions, world_facts, vary)


def read(path: Path) -> Demo:
    return parse(read_input(path, "demonstration file"), str(path))


def _round(v: float) -> float:
    return float(f"{v:.9g}")


def dumps(header: dict, samples: list[dict]) -> str:
    """The file's text: the header, then one sample per line (numbers to 9 digits)."""
    head = {"format": FORMAT, "version": VERSION, **header}
    if "world_facts" in head:
        head["world_facts"] = sorted(head["world_facts"])
    if "bodies" in head:
        head["bodies"] = {name: {k: [_round(v) for v in values] for k, values in pose.items()}
                          for name, pose in head["bodies"].items()}
    lines = [json.dumps(head, sort_keys=True, separators=(",", ":"))]
    for s in samples:
        row = {"t": _round(s["t"]), "position": [_round(v) for v in s["position"]],
               "orientation": [_round(v) for v in s["orientation"]], "gripper": _round(s["gripper"]),
               "joints": [_round(v) for v in s.get("joints", ())]}
        if head.get("conditions") and s.get("facts") is not None:
            row["facts"] = sorted(s["facts"])
        lines.append(json.dumps(row, separators=(",", ":")))
    return "\n".join(lines) + "\n"
