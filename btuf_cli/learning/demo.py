"""The demonstration file: JSON Lines, one header line and then one line per sample.

An open format, so that demonstrations recorded elsewhere (a real robot, a haptic
device) can be converted to it. The README's "Teaching a skill by demonstration"
documents every field. Pure Python: reading a demonstration imports nothing heavy.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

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


def _numbers(value, count, what, where) -> tuple:
    if not isinstance(value, list) or (count is not None and len(value) != count) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
        size = f"{count} " if count is not None else ""
        raise BtufError(f"{where}: {what} must be a list of {size}finite numbers")
    return tuple(float(v) for v in value)


def _pose(value, what, where) -> dict:
    if not isinstance(value, dict):
        raise BtufError(f"{where}: {what} must be a table with position and orientation")
    return {"position": list(_numbers(value.get("position"), 3, f"{what}.position", where)),
            "orientation": list(_unit(_numbers(value.get("orientation"), 4, f"{what}.orientation", where),
                                      f"{what}.orientation", where))}


def _unit(q, what, where) -> tuple:
    n = math.sqrt(sum(v * v for v in q))
    if not 0.9 < n < 1.1:
        raise BtufError(f"{where}: {what} is no unit quaternion (norm {n:.3g})")
    return tuple(v / n for v in q)


def parse(data: bytes, where: str) -> Demo:
    """A demonstration from the file's bytes; BtufError naming the line for anything wrong."""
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
            rows.append((number, json.loads(line)))
        except ValueError as exc:
            last = number == len(lines) and truncated
            why = "truncated (the last line is incomplete)" if last else f"line {number} is no JSON ({exc.msg})"
            raise BtufError(f"{where}: {why}") from None
    number, header = rows[0]
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise BtufError(f"{where}: line 1 must be the header {{\"format\": \"{FORMAT}\", ...}}")
    if header.get("version") != VERSION:
        raise BtufError(f"{where}: demonstration format version {header.get('version')!r} (this btuf reads {VERSION})")
    bodies = header.get("bodies", {})
    if not isinstance(bodies, dict):
        raise BtufError(f"{where}: header.bodies must be a table of body poses")
    bodies = {str(name): _pose(pose, f"header.bodies.{name}", where) for name, pose in sorted(bodies.items())}
    conditions = timeline.conditions_of(header, where)
    samples = []
    for number, row in rows[1:]:
        at = f"{where} line {number}"
        if not isinstance(row, dict):
            raise BtufError(f"{at}: a sample must be a JSON object")
        t = _numbers([row.get("t")], 1, "t", at)[0] if "t" in row else None
        if t is None:
            raise BtufError(f"{at}: a sample needs its time t (s)")
        sample = Sample(
            t=t,
            position=_numbers(row.get("position"), 3, "position", at),
            orientation=_unit(_numbers(row.get("orientation"), 4, "orientation", at), "orientation", at),
            gripper=_numbers([row.get("gripper", 0.0)], 1, "gripper", at)[0],
            joints=_numbers(row.get("joints", []), None, "joints", at),
            facts=timeline.facts_of(row, conditions, at),
        )
        if samples and sample.t <= samples[-1].t:
            raise BtufError(f"{at}: time does not increase (t = {sample.t:g} after {samples[-1].t:g})")
        samples.append(sample)
    if len(samples) < MIN_SAMPLES:
        raise BtufError(f"{where}: too few samples ({len(samples)}; a demonstration needs at least {MIN_SAMPLES})")
    return Demo(where, header, tuple(samples), hashlib.sha256(data).hexdigest(), bodies, conditions)


def read(path: Path) -> Demo:
    return parse(read_input(path, "demonstration file"), str(path))


def _round(v: float) -> float:
    return float(f"{v:.9g}")


def dumps(header: dict, samples: list[dict]) -> str:
    """The file's text: the header, then one sample per line (numbers to 9 digits)."""
    head = {"format": FORMAT, "version": VERSION, **header}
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
