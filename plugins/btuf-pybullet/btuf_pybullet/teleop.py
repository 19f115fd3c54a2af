"""Teleoperation in this world (``btuf demo record``): the hand follows a Cartesian target
that held keys move, through inverse kinematics and joint position control — real
physics, nothing is teleported once the session runs.

The session itself (keys, recording, finishing) is btuf's (btuf_cli/learning/teleop.py);
this module is the simulator's side of the hook: start, move, the window's keyboard and
its on-screen text.
"""

from __future__ import annotations

from . import geom
from .quiet_pybullet import p
from .robot import FINGER_OPEN

#: where the target may go: x and y (m, world), z above the table top (m)
WORKSPACE = {"x": (0.25, 0.80), "y": (-0.40, 0.40), "z": (0.012, 0.45)}
#: PyBullet key codes of btuf's key names (btuf_cli.learning.keys)
CODES = {ord(k): k for k in "wsadrfzxtgyhoc"}
CODES.update({ord(" "): "space", p.B3G_RETURN: "enter"})
#: how far the hand may tilt or roll away from pointing down (rad)
TIP_LIMIT = 1.0
TEXT_COLOR = [0.1, 0.1, 0.1]
STATUS_COLOR = [0.8, 0.1, 0.1]


class Teleop:
    """The Cartesian target the keys move, and the window's text."""

    def __init__(self, world):
        self.world = world
        robot = world.robot
        robot.place_joints(world.scene.robot.home, FINGER_OPEN)  # a demonstration starts where skills start
        pos, orn = robot.ee()
        self.position = list(pos)
        self.yaw = geom.yaw_of(orn)
        self.tilt = self.roll = 0.0  # fingers tipped towards +x, towards +y (rad)
        self.seed = robot.q()
        self.text_ids: list[int] = []
        self.texts: list[str] = []
        if world.gui:  # the letters are btuf's keys, not PyBullet's window shortcuts
            p.configureDebugVisualizer(p.COV_ENABLE_KEYBOARD_SHORTCUTS, 0, physicsClientId=world.client)

    def move(self, jog: dict, gripper: str | None) -> None:
        w = self.world
        dt = w.tick_period
        for i, axis in enumerate("xyz"):
            lo, hi = WORKSPACE[axis]
            if axis == "z":
                lo, hi = lo + w.table_top, hi + w.table_top
            self.position[i] = min(hi, max(lo, self.position[i] + jog.get(axis, 0.0) * dt))
        self.yaw += jog.get("yaw", 0.0) * dt
        self.tilt = min(TIP_LIMIT, max(-TIP_LIMIT, self.tilt + jog.get("tilt", 0.0) * dt))
        self.roll = min(TIP_LIMIT, max(-TIP_LIMIT, self.roll + jog.get("roll", 0.0) * dt))
        q, _ = w.robot.ik_local(self.position, self.orientation(), self.seed)
        self.seed = q
        w.robot.command(q)
        if gripper is not None:
            w.robot.grip(FINGER_OPEN if gripper == "open" else 0.0)

    def orientation(self):
        """The hand's target: pointing down turned by yaw, then tipped about the world's y axis
        (tilt: fingers towards +x) and x axis (roll: fingers towards +y)."""
        down = geom.top_down(self.yaw)
        tipped = geom.qmul(geom.qaxis((0.0, 1.0, 0.0), -self.tilt), down)
        return geom.qmul(geom.qaxis((1.0, 0.0, 0.0), self.roll), tipped)

    def keys(self) -> tuple[set, list]:
        events = p.getKeyboardEvents(physicsClientId=self.world.client)
        held = {CODES[c] for c, state in events.items() if c in CODES and state & p.KEY_IS_DOWN}
        pressed = sorted(CODES[c] for c, state in events.items() if c in CODES and state & p.KEY_WAS_TRIGGERED)
        return held, pressed

    def text(self, lines, status) -> list[int]:
        """Show the key help and the status in the window (debug text above the table's far end)."""
        c = self.world.client
        x0 = self.world.table_footprint[1] - 0.55
        top = self.world.table_top + 0.55
        entries = [(status, STATUS_COLOR, 1.6)] + [(line, TEXT_COLOR, 1.1) for line in lines]
        ids = []
        for i, (line, color, size) in enumerate(entries):
            if i < len(self.text_ids) and self.texts[i] == line:  # shown already: each text costs a redraw
                ids.append(self.text_ids[i])
                continue
            kwargs = {"replaceItemUniqueId": self.text_ids[i]} if i < len(self.text_ids) else {}
            ids.append(p.addUserDebugText(line, [x0, 0.45, top - 0.035 * i], textColorRGB=color, textSize=size,
                                          physicsClientId=c, **kwargs))
        self.text_ids, self.texts = ids, [line for line, _, _ in entries]
        return ids
