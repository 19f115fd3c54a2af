"""The behaviours: a skill and a condition built on the PyBullet world's public API only."""

from __future__ import annotations

import math

from btuf_pybullet import api

FINGER_HALF = 0.0165   # m: half the closed fingers' thickness along the push
CLEARANCE = 0.03       # m between the fingers and the object before the push
PUSH_HEIGHT = 0.022    # m: the grasp point above the table top (finger tips about 1 cm above it)
TARGET = "push_target"  # blackboard: where the last successful push left the object ([x, y])


def pushed(world, target):
    """None when the object rests on the table within 2 cm of ``target`` ([x, y]), else why not."""
    if target is None:
        return "no push has succeeded"
    reason = api.resting_on_table(world, world.object, world.object_size)
    if reason:
        return "the object: " + reason
    d = api.hdist(world.object_pose()[0], target)
    return None if d < 0.02 else f"the object lies {d * 100:.1f} cm from where it was pushed to"


class PushObjectSideways(api.MotionSkill):
    """Close the fingers, lower them beside the object, slide it ``dy`` along the table, retreat."""

    default_timeout = 15.0

    def __init__(self, world, speed=1.0, timeout=None, dy=0.08, name=None):
        super().__init__(world, speed, timeout, name)
        self.dy = dy
        self.target = None

    def precondition(self):
        reason = api.arm_blocked_by_table(self.world)
        if reason:
            return reason + " (run FreeArmFromUnderneathTable first)"
        if api.object_grasped(self.world) is None:
            return "the object is held"
        return None

    def plan(self):
        w = self.world
        obj, _ = w.object_pose()
        side = 1.0 if self.dy >= 0 else -1.0
        x0, x1, y0, y1 = w.table_footprint
        target = [obj[0], obj[1] + self.dy]
        if not y0 + 0.05 < target[1] < y1 - 0.05:
            return f"the target ({target[0]:.2f}, {target[1]:.2f}) is not on the table"
        # Fingers close along (sin psi, -cos psi, 0): at psi = pi/2 along x, so the closed
        # fingers are widest across the push, which runs along y.
        psi = math.pi / 2
        orn = api.top_down(psi)
        z = w.table_top + PUSH_HEIGHT
        start = [obj[0], obj[1] - side * (w.object_size / 2 + FINGER_HALF + CLEARANCE), z]
        end = [obj[0], target[1] - side * (w.object_size / 2 + FINGER_HALF), z]
        above = [start[0], start[1], z + 0.10]
        q_above, reason = api.reach_ik(w, above, orn, seed=w.robot.q(), q7=api.wrist_rest(psi), what="push start")
        if reason:
            return reason
        _, reason = api.reach_ik(w, end, orn, seed=q_above, q7=api.wrist_rest(psi), what="push end")
        if reason:
            return reason
        self.target = target
        return api.retreat_up(w, w.robot.ee()[1], above[2], self.speed) + [
            api.Grip(0.0, min_time=0.1, max_time=1.0),
            api.JointMove(q_above, self.speed, "over the push start"),
            api.LinearMove(start, orn, 0.4 * self.speed, label="down beside the object"),
            api.LinearMove(end, orn, 0.3 * self.speed, label="push"),
            api.LinearMove(lambda world: api.add(world.robot.ee()[0], [0.0, -side * 0.02, 0.0]), orn,
                           0.3 * self.speed, label="back off"),
            api.LinearMove(lambda world: api.add(world.robot.ee()[0], [0.0, 0.0, 0.10]), orn, 0.6 * self.speed,
                           label="retreat"),
        ]

    def succeeded(self):
        # A run's SUCCESS does not check the goal again: the skill checks what it achieves.
        reason = pushed(self.world, self.target)
        if reason is None:
            api.publish(TARGET, self.target)
        return reason


class ObjectPushedSideways(api.WorldCondition):
    """A push succeeded and the object rests on the table where it was pushed to."""

    def test(self):
        return pushed(self.world, api.read(TARGET))
