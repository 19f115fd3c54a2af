"""The teleoperation keys and the key script (``btuf demo record --keys FILE``).

The keys are btuf's, the same for every simulator: a simulator's window maps its
keyboard onto these names, and a key script names them, so a demonstration shown in the
window can be written down and replayed headless. Pure Python.

A key script is text, one key per line::

    # TIME KEY [DURATION]     seconds since the session started (simulated time)
    0.5   w   1.20            hold w (forward) from 0.5 s for 1.2 s
    0.5   space               press space (start recording) at 0.5 s

A motion key (w s a d r f z x t g y h) needs a DURATION: how long it is held; the other keys are
pressed once and take none. Times never go back; ``#`` starts a comment. The session
ends when ``enter`` (finish) is pressed, so every script presses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from btuf_cli.document.store import read_input
from btuf_cli.errors import BtufError

#: motion keys: name → (axis, sign, what it does); held, they move the hand
MOTION = {
    "w": ("x", +1, "hand forward (+x, away from the robot)"),
    "s": ("x", -1, "hand back (-x)"),
    "a": ("y", +1, "hand left (+y)"),
    "d": ("y", -1, "hand right (-y)"),
    "r": ("z", +1, "hand up (+z)"),
    "f": ("z", -1, "hand down (-z)"),
    "z": ("yaw", +1, "turn the hand left (+yaw)"),
    "x": ("yaw", -1, "turn the hand right (-yaw)"),
    "t": ("tilt", +1, "tilt the hand: fingers forward (+x)"),
    "g": ("tilt", -1, "tilt the hand: fingers back (-x)"),
    "y": ("roll", +1, "roll the hand: fingers left (+y)"),
    "h": ("roll", -1, "roll the hand: fingers right (-y)"),
}
#: press keys: name → (action, what it does)
PRESS = {
    "o": ("open", "open the gripper"),
    "c": ("close", "close the gripper"),
    "space": ("record", "start / stop recording (a new start discards the last recording)"),
    "enter": ("finish", "finish: write the demonstration and quit"),
}
KEYS = tuple(MOTION) + tuple(PRESS)
#: how fast a held key moves the hand: m/s along x, y, z; rad/s about the vertical
SPEED = {"x": 0.1, "y": 0.1, "z": 0.1, "yaw": 0.5}
SPEED.update(tilt=0.5, roll=0.5)  # rad/s about the world's y and x axes
EPSILON = 1e-9
#: The longest a key script may last, in simulated seconds: a demonstration takes minutes,
#: and a script is played tick by tick, so ``1e300 enter`` would otherwise record forever.
MAX_SECONDS = 3600.0


def help_lines() -> list[str]:
    """What the window shows: one line per key."""
    return [f"{k:>5}  {MOTION[k][2]}" for k in MOTION] + [f"{k:>5}  {PRESS[k][1]}" for k in PRESS]


@dataclass(frozen=True)
class Press:
    time: float
    key: str
    duration: float = 0.0  # 0: a press, else how long the key is held (s)
    line: int = 0


def _number(text: str, what: str, at: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise BtufError(f"{at}: {what} {text!r} is not a number of seconds") from None
    if not math.isfinite(value) or value < 0:
        raise BtufError(f"{at}: {what} {text!r} must be a finite number of seconds, 0 or more")
    return value


def parse(text: str, where: str) -> tuple[Press, ...]:
    """The presses of a key script; BtufError naming the line for anything wrong."""
    presses: list[Press] = []
    finish = None
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        at = f"{where} line {number}"
        fields = line.split()
        if len(fields) not in (2, 3):
            raise BtufError(f"{at}: expected TIME KEY [DURATION], got {line!r}")
        time = _number(fields[0], "the time", at)
        key = fields[1].lower()
        if key not in KEYS:
            raise BtufError(f"{at}: unknown key {fields[1]!r} (keys: {' '.join(KEYS)})")
        if key in MOTION:
            if len(fields) != 3:
                raise BtufError(f"{at}: {key} moves the hand while held: give its DURATION in seconds")
            duration = _number(fields[2], "the duration", at)
            if duration <= 0:
                raise BtufError(f"{at}: the duration must be more than 0 s")
        elif len(fields) == 3:
            raise BtufError(f"{at}: {key} is pressed, not held: give no duration")
        else:
            duration = 0.0
        if time + duration > MAX_SECONDS:
            raise BtufError(f"{at}: ends after {MAX_SECONDS:g} s (btuf's limit for a key script: "
                            f"{MAX_SECONDS / 60:g} simulated minutes)")
        if presses and time < presses[-1].time:
            raise BtufError(f"{at}: time goes back ({time:g} s after {presses[-1].time:g} s)")
        if finish is not None:
            raise BtufError(f"{at}: comes after enter (finish) on line {finish.line}")
        press = Press(time, key, duration, number)
        if key == "enter":
            finish = press
        presses.append(press)
    if finish is None:
        raise BtufError(f"{where}: the key script never presses enter (finish)")
    return tuple(presses)


def read(path: Path) -> tuple[Press, ...]:
    data = read_input(path, "key script")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise BtufError(f"{path}: not a UTF-8 text file (a key script is text)") from None
    return parse(text, str(path))


class Script:
    """A key script played back tick by tick: ``keys(t)`` is what a keyboard would report
    before the tick at simulated time ``t`` (seconds since the session started)."""

    def __init__(self, presses):
        self.presses = tuple(presses)
        self.next = 0  # the first press not yet reported

    def keys(self, t: float) -> tuple[set, list]:
        """(the keys held now, the keys pressed since the last call, in order)."""
        held = {p.key for p in self.presses if p.duration and p.time <= t + EPSILON < p.time + p.duration}
        pressed = []
        while self.next < len(self.presses) and self.presses[self.next].time <= t + EPSILON:
            press = self.presses[self.next]
            if not press.duration:
                pressed.append(press.key)
            self.next += 1
        return held, pressed
