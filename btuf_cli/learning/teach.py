"""Fitting a learned skill to demonstrations: a Cartesian DMP for the hand's pose, the
gripper as open/close events, and the file's provenance. Deterministic: the same
demonstrations give the same numbers, so the same bytes.
"""

from __future__ import annotations

import numpy as np

from btuf_cli.errors import BtufError
from btuf_cli.learning import frames, skillfile
from btuf_cli.learning.primitive import wxyz

N_WEIGHTS = 20   # basis functions per dimension
ALPHA_Y = 25.0   # the transformation system's gains (critically damped: beta = alpha / 4)
BETA_Y = 6.25
DIGITS = 9       # significant digits written to the file


def _r(v: float) -> float:
    return float(f"{float(v):.{DIGITS}g}")


def trajectory(demo, frame: str, body: str):
    """Times from 0 and states (x, y, z, qw, qx, qy, qz) of a demonstration in the frame."""
    reference = None
    if frame == "object":
        reference = demo.bodies.get(body)
        if reference is None:
            known = ", ".join(demo.bodies) or "none"
            raise BtufError(f"{demo.where}: --frame object needs the start pose of {body!r} in the header's "
                            f"bodies (it has: {known})")
    t0 = demo.samples[0].t
    T, Y = [], []
    last = None
    for s in demo.samples:
        pos, orn = frames.into(reference, s.position, s.orientation)
        q = wxyz(orn)
        if last is not None and np.dot(q, last) < 0:  # keep the quaternions on one hemisphere
            q = [-v for v in q]
        last = q
        T.append(s.t - t0)
        Y.append(list(pos) + list(q))
    return np.asarray(T), np.asarray(Y)


def gripper_events(demo) -> list[dict]:
    """The gripper as events: its state at the start, then each change of open/closed
    (threshold: half-way between the demonstration's least and largest opening)."""
    widths = [s.gripper for s in demo.samples]
    lo, hi = min(widths), max(widths)
    t0 = demo.samples[0].t
    if hi - lo < 0.01:  # it did not move: keep it as it was
        return [{"t": 0.0, "action": "open" if widths[0] > 0.02 else "close"}]
    middle = (lo + hi) / 2
    events, state = [], None
    for s in demo.samples:
        now = "open" if s.gripper > middle else "close"
        if now != state:
            events.append({"t": _r(s.t - t0), "action": now})
            state = now
    return events


def fit(name: str, demos: list, frame: str, body: str = "object", description: str | None = None,
        requires=(), achieves=(), violates=(), simulator: str | None = None) -> dict:
    """The learned-skill document for ``demos`` (several: their primitives averaged)."""
    from movement_primitives.dmp import CartesianDMP

    if frame not in frames.FRAMES:
        raise BtufError(f"unknown frame {frame!r} (use {' or '.join(frames.FRAMES)})")
    simulators = {d.header.get("simulator") for d in demos}
    if simulator is None:
        if len(simulators) != 1 or None in simulators:
            raise BtufError("the demonstrations name different simulators (or none): give --simulator")
        simulator = simulators.pop()
    weights, times, starts, goals = [], [], [], []
    for demo in demos:
        T, Y = trajectory(demo, frame, body)
        dmp = CartesianDMP(execution_time=float(T[-1]), dt=float(np.median(np.diff(T))), n_weights_per_dim=N_WEIGHTS,
                           alpha_y=ALPHA_Y, beta_y=BETA_Y)
        dmp.imitate(T, Y)
        weights.append(dmp.get_weights())
        times.append(float(T[-1]))
        starts.append(Y[0])
        goals.append(Y[-1])
    goal = np.mean(goals, axis=0)
    goal[3:] /= np.linalg.norm(goal[3:])
    start = np.mean(starts, axis=0)
    start[3:] /= np.linalg.norm(start[3:])
    sources = ", ".join(d.where for d in demos)
    doc = {
        "format": skillfile.FORMAT,
        "version": skillfile.VERSION,
        "name": name,
        "description": description or f"Learned from demonstration ({sources}); frame: {frame}.",
        "simulator": simulator,
        "frame": frame,
    }
    if frame == "object":
        doc["body"] = body
    doc.update(requires=list(requires), achieves=list(achieves), violates=list(violates))
    doc["primitive"] = {
        "kind": skillfile.KIND,
        "execution_time": _r(np.mean(times)),
        "n_weights_per_dim": N_WEIGHTS,
        "alpha_y": ALPHA_Y,
        "beta_y": BETA_Y,
        "start": [_r(v) for v in start],
        "goal": [_r(v) for v in goal],
        "weights": [_r(v) for v in np.mean(weights, axis=0)],
    }
    doc["gripper"] = {"events": gripper_events(demos[0])}
    doc["demos"] = [
        {"file": d.where, "sha256": d.sha256, "samples": len(d.samples),
         **{k: d.header[k] for k in ("scene", "seed", "source") if k in d.header}}
        for d in demos
    ]
    return skillfile.check(doc, f"the skill {name}")
