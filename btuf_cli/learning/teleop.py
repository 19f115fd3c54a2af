"""A teleoperation session (``btuf demo record``): keys move the hand, a recording is
started and stopped, ``enter`` finishes; the samples become a demonstration file.

The session is btuf's, the same for every simulator; the simulator moves its robot and
reads its window's keyboard through the teleoperation hook (``SimulatorInterface`` in
btuf_cli/api.py): ``teleop_start()``, ``teleop(jog, gripper)`` before each tick,
``teleop_keys()`` (a window's keyboard) and ``teleop_text(lines, status)`` (on-screen
help), with ``demo_bodies()`` and ``demo_sample()`` as ``run --record-demo`` uses them.
"""

from __future__ import annotations

import time as clock

from btuf_cli.errors import BtufError
from btuf_cli.learning import keys, timeline

NEEDED = ("teleop_start", "teleop", "demo_sample", "demo_bodies")


def require(sim, name: str, keyboard: bool) -> None:
    for method in NEEDED + (("teleop_keys",) if keyboard else ()):
        if not callable(getattr(sim, method, None)):
            raise BtufError(f"the simulator {name!r} offers no teleoperation (it has no {method} method)")


def jog_of(held) -> dict:
    """The hand's velocity the held keys ask for: {x, y, z (m/s), yaw (rad/s)}."""
    jog = {axis: 0.0 for axis in keys.SPEED}
    for key in held:
        if key in keys.MOTION:
            axis, sign, _ = keys.MOTION[key]
            jog[axis] += sign * keys.SPEED[axis]
    return jog


def session(sim, script=None, pace: bool = False) -> dict:
    """Run a session on a reset simulator until ``enter``: from ``script`` (a ``keys.Script``)
    or, without one, from the window's keyboard. Returns the last recording:
    {"samples": [...], "bodies": {...}, "seconds": session length, "conditions": the
    simulator's conditions its samples' facts are measured over (or None), "world_facts":
    those that held before the session put the arm at home (or None)}."""
    show = getattr(sim, "teleop_text", None)
    show = show if callable(show) else None
    began = timeline.holding(sim)  # the world's own start, not the session's
    sim.teleop_start()
    t0, wall0 = sim.time, clock.monotonic()
    recording, samples, bodies = False, [], {}
    status = None
    while True:
        t = sim.time - t0
        held, pressed = script.keys(t) if script is not None else sim.teleop_keys()
        gripper, finish = None, False
        for key in pressed:
            action = keys.PRESS[key][0]
            if action == "finish":
                finish = True
                break
            if action == "record":
                recording = not recording
                if recording:
                    samples, bodies = [], sim.demo_bodies()
            else:
                gripper = action
        if finish:
            break
        if show is not None:
            now = f"RECORDING {len(samples) * sim.tick_period:4.1f} s" if recording else (
                f"recorded {len(samples)} samples (space: record again)" if samples else "space: start recording")
            if now != status and (not recording or len(samples) % 15 == 0):  # twice a second
                show(keys.help_lines(), now)
                status = now
        sim.teleop(jog_of(held), gripper)
        sim.step()
        if recording:
            samples.append(sim.demo_sample())
        if pace:
            ahead = (sim.time - t0) - (clock.monotonic() - wall0)
            if ahead > 0:
                clock.sleep(ahead)
    return {"samples": samples, "bodies": bodies, "seconds": sim.time - t0, "conditions": timeline.measured(sim),
            "world_facts": began}
