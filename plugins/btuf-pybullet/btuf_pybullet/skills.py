"""The nine skills of the thesis's handout, as resumable, guarded py_trees actions.

Factories are the classes: ``Skill(world, **params)``. Each plan starts from where
the arm is now; see skill_base.py for refusals, guards, timeouts and outcomes.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

from __future__ import annotations

import math

from . import board, geom, handling, state
from .motion import Check, Do, Grip, JointMove, LinearMove, Settle, Then, lies_still
from .robot import ARM, FINGER_OPEN
from .skill_base import NON_FINGER_LINKS, MotionSkill

HOVER = 0.12        # m above the object's centre before the final descent
IK_TOLERANCE = 0.005
SWING_OUT = 1.6     # rad of joint 1 that takes the tucked arm out from under the table


def grasp_yaw(yaw: float) -> float:
    """Hand yaw for a top-down grasp across a body's x faces: fingers close along its x axis."""
    return math.pi / 2 + geom.wrap(yaw, math.pi / 2)


def wrist_rest(psi: float) -> float:
    """The wrist joint (q7) that a top-down hand of yaw ``psi`` ends near: the rest posture
    to give ``reach_ik`` so that IK converges to a comfortable arm."""
    return 0.785 - psi


def reach_ik(world, pos, orn, seed=None, q7=None, what="target"):
    """Joint values for a pose, or a failure reason when it is out of reach (pitfall 5)."""
    q, err = world.robot.ik(pos, orn, seed=seed, q7_rest=q7)
    if err > IK_TOLERANCE:
        return None, f"the {what} is out of reach (IK error {min(err, 1.0) * 100:.1f} cm)"
    return q, None


def retreat_up(world, orn, height, speed):
    """Segments that lift the hand straight up to ``height`` first, when it is lower (pitfall 4)."""
    ee, _ = world.robot.ee()
    if ee[2] >= height - 0.01:
        return []
    return [LinearMove([ee[0], ee[1], height], orn, speed, label="retreat")]


def free_arm_segments(world, speed):
    """Swing the tucked arm sideways out from under the table, unfold it there, swing back home."""
    home = list(world.scene.robot.home)
    q = world.robot.q()
    out = list(q)
    out[0] = SWING_OUT
    unfolded = list(home)
    unfolded[0] = SWING_OUT
    segs = []
    if abs(q[0] - SWING_OUT) > 0.02:
        segs.append(JointMove(out, speed, "swing out"))
    segs += [Do(lambda world: world.robot.grip(FINGER_OPEN)),  # out in the open: ready to grasp
             JointMove(unfolded, speed, "unfold"), JointMove(home, speed, "swing back")]
    return segs


class FreeArmFromUnderneathTable(MotionSkill):
    """Bring the arm out from under the table top to its home pose; succeeds at once if free."""

    default_timeout = 15.0

    def done_already(self):
        return state.arm_free(self.world)

    def plan(self):
        return free_arm_segments(self.world, self.speed)

    def succeeded(self):
        board.publish(board.ARM_FREE, True)


class ReachObjectWithArm(MotionSkill):
    """Move the open gripper over the object, then straight down around it."""

    def __init__(self, world, speed=1.0, timeout=None, hover=HOVER, name=None):
        super().__init__(world, speed, timeout, name)
        self.hover = hover

    def precondition(self):
        reason = state.arm_blocked_by_table(self.world)
        if reason:
            return reason + " (run FreeArmFromUnderneathTable first)"
        board.publish(board.ARM_FREE, True)
        return None

    def done_already(self):
        return state.object_reached(self.world) is None

    def plan(self):
        w = self.world
        leaning = w.normal_force(w.robot.body, w.object) > 0.0  # fell out of the hand and rests against it
        if leaning or not lies_still(w, w.object):  # knocked or slipping: aim where it comes to rest
            segs = [Do(lambda world: world.robot.grip(FINGER_OPEN))]
            if leaning:
                ee, orn = w.robot.ee()
                segs += retreat_up(w, orn, ee[2] + 0.05, self.speed)
            return segs + [Settle(w.object), Then(lambda world: self.approach())]
        return self.approach()

    def approach(self):
        """The reach from here to where the object is now (segments, or why not)."""
        w = self.world
        obj, orn_obj = w.object_pose()
        psi = grasp_yaw(geom.yaw_of(orn_obj))
        orn = geom.top_down(psi)
        hover = [obj[0], obj[1], obj[2] + self.hover]
        q_hover, reason = reach_ik(w, hover, orn, seed=w.robot.q(), q7=wrist_rest(psi), what="object")
        if reason:
            return reason
        ee, _ = w.robot.ee()
        segs = [Do(lambda world: world.robot.grip(FINGER_OPEN))]
        above = geom.hdist(ee, obj) < 0.01 and obj[2] - 0.02 < ee[2] < hover[2] + 0.01
        if not above:
            segs += retreat_up(w, w.robot.ee()[1], hover[2], self.speed)
            segs.append(JointMove(q_hover, self.speed, "reach"))
        segs.append(LinearMove(obj, orn, 0.4 * self.speed, label="descend"))
        segs.append(Grip(FINGER_OPEN, min_time=0.0))
        segs.append(Check(state.object_reached))
        return segs


class GraspObjectWithGripper(MotionSkill):
    """Close the fingers; succeed only when both press on the object (it is held by friction)."""

    default_timeout = 4.0

    def done_already(self):
        return state.object_grasped(self.world) is None

    def plan(self):
        return [Grip(0.0, min_time=0.2, max_time=2.0), Check(state.object_grasped)]

    def succeeded(self):
        w = self.world
        board.publish(board.OBJECT_GRASPED, True)
        board.publish(board.PICK_POSITION, w.object_pose()[0])


class LiftObjectFromTableWithArm(MotionSkill):
    """Lift the held object straight up until its bottom is ``height`` above the table."""

    default_timeout = 6.0

    def __init__(self, world, speed=1.0, timeout=None, height=0.15, name=None):
        super().__init__(world, speed, timeout, name)
        self.height = height

    def precondition(self):
        return state.object_grasped(self.world)

    def _missing(self):
        w = self.world
        return w.table_top + self.height - state.object_bottom(w)

    def done_already(self):
        return self._missing() < 0.005

    def plan(self):
        w = self.world
        ee, orn = w.robot.ee()
        # Far out on the table the arm cannot lift the full height: lift as high as it can,
        # but at least clearly off the table (later skills do not assume the full height).
        least = state.LIFTED + 0.01 - (state.object_bottom(w) - w.table_top)
        rise, reason = self._missing(), None
        while True:
            goal = [ee[0], ee[1], ee[2] + rise]
            reason = reach_ik(w, goal, orn, seed=w.robot.q(), what="lift height")[1]
            if reason is None or rise <= least:
                break
            rise = max(least, rise - 0.02)
        if reason:
            return reason
        return [LinearMove(goal, orn, 0.6 * self.speed, label="lift"), Check(state.object_grasped)]

    def watch(self):
        return state.object_grasped(self.world)


class InspectObjectWhileLiftedFromTable(MotionSkill):
    """Show the held object to the inspection camera: turn it about the vertical, then tilt it."""

    default_timeout = 25.0

    def precondition(self):
        return state.object_lifted(self.world)

    def plan(self):
        w = self.world
        ins = w.scene.inspection
        _, orn = w.robot.ee()
        o0 = geom.top_down(geom.yaw_of(orn))
        view = geom.sub(ins.camera, ins.position)
        axis = [-view[1], view[0], 0.0]
        n = geom.norm(axis) or 1.0
        axis = geom.scale(axis, 1.0 / n)
        z = (0.0, 0.0, 1.0)
        orns = [o0, geom.qmul(geom.qaxis(z, ins.yaw), o0), geom.qmul(geom.qaxis(z, -ins.yaw), o0), o0,
                geom.qmul(geom.qaxis(axis, ins.tilt), o0), geom.qmul(geom.qaxis(axis, -ins.tilt), o0), o0]
        q = w.robot.q()
        segs = []
        for i, o in enumerate(orns):
            q7 = q[6] + (geom.yaw_of(orns[i - 1]) - geom.yaw_of(o) if i else 0.0)
            q, reason = reach_ik(w, ins.position, o, seed=q, q7=q7, what="inspection pose")
            if reason:
                return reason
            segs.append(JointMove(q, 0.8 * self.speed, "inspect"))
        return segs

    def watch(self):
        return state.object_grasped(self.world)

    def succeeded(self):
        # What the camera saw is the world's own record (handling.py), as for a person's inspection.
        return handling.object_inspected(self.world)


class PlaceObjectOnTable(MotionSkill):
    """Put the held object down where it was picked (+dx, dy), open, retreat straight up."""

    default_timeout = 15.0
    default_dx = 0.0

    def __init__(self, world, speed=1.0, timeout=None, dx=None, dy=0.0, name=None):
        super().__init__(world, speed, timeout, name)
        self.dx = self.default_dx if dx is None else dx
        self.dy = dy

    def precondition(self):
        reason = state.object_grasped(self.world)
        return "nothing is held" if reason else None

    def plan(self):
        w = self.world
        pick = board.read(board.PICK_POSITION) or w.object_start
        target = [pick[0] + self.dx, pick[1] + self.dy]
        x0, x1, y0, y1 = w.table_footprint
        if not (x0 + 0.05 < target[0] < x1 - 0.05 and y0 + 0.05 < target[1] < y1 - 0.05):
            return f"the target ({target[0]:.2f}, {target[1]:.2f}) is not on the table"
        ee, ee_orn = w.robot.ee()
        obj, _ = w.object_pose()
        rel = geom.rotate(geom.qconj(ee_orn), geom.sub(obj, ee))  # where the object sits in the hand
        psi = geom.yaw_of(ee_orn)
        orn = geom.top_down(psi)
        offset = geom.rotate(orn, rel)
        rest_z = w.table_top + w.object_size / 2

        def ee_for(z):
            return geom.sub([target[0], target[1], z], offset)

        hover, final = ee_for(rest_z + 0.07), ee_for(rest_z - 0.01)
        q_hover, reason = reach_ik(w, hover, orn, seed=w.robot.q(), q7=wrist_rest(psi), what="place target")
        if reason:
            return reason
        if reach_ik(w, ee_for(rest_z), orn, seed=q_hover, what="place target")[1]:
            return "the place target is out of reach"
        self.target = target

        def touched_down(world):
            return world.normal_force(world.object, world.table) > 0.3

        return retreat_up(w, ee_orn, hover[2], self.speed) + [
            JointMove(q_hover, self.speed, "carry"),
            LinearMove(final, orn, 0.3 * self.speed, until=touched_down, label="put down"),
            Grip(FINGER_OPEN, min_time=0.2),
            LinearMove(lambda world: geom.add(world.robot.ee()[0], [0, 0, 0.10]), orn, 0.6 * self.speed,
                       label="retreat"),
            Check(lambda world: _placed_reason(world, self.target)),
        ]

    def succeeded(self):
        board.publish(board.OBJECT_GRASPED, False)
        board.publish(board.PLACE_TARGET, list(self.target))


def _placed_reason(world, target):
    reason = state.resting_on_table(world, world.object, world.object_size)
    if reason:
        return "the object: " + reason
    d = geom.hdist(world.object_pose()[0], target)
    return None if d < 0.02 else f"the object landed {d * 100:.1f} cm from the target"


class PlaceObjectFurtherAwayOnTable(PlaceObjectOnTable):
    """Like PlaceObjectOnTable, but ``dx`` (default 0.10 m) further from the robot."""

    default_dx = 0.10


class RemoveObstacleWithGripper(MotionSkill):
    """Grasp the obstacle from above, carry it ``aside`` metres sideways, put it down, let go."""

    default_timeout = 30.0
    obstacle_guard = 0.003  # the hand comes close above it; the fingers may touch it
    obstacle_links = NON_FINGER_LINKS

    def __init__(self, world, speed=1.0, timeout=None, aside=0.25, name=None):
        super().__init__(world, speed, timeout, name)
        self.aside = aside

    def precondition(self):
        return state.arm_blocked_by_table(self.world)

    def done_already(self):
        return state.obstacle_removed(self.world) is None

    def guard(self):
        return super().guard() + [(self.world.object, 0.008, None, "object")]  # keep off the object

    def plan(self):
        w = self.world
        obs, orn_obs = w.object_pose(w.obstacle)
        obj, _ = w.object_pose()
        size = w.scene.obstacle.size
        # Fingers close across the obstacle's width (its y faces): they stay clear of the object.
        psi = geom.wrap(geom.yaw_of(orn_obs), math.pi)
        orn = geom.top_down(psi)
        top = obs[2] + size[2] / 2
        grasp = [obs[0], obs[1], top - 0.025]
        hover = [obs[0], obs[1], top + 0.10]
        side = -1.0 if obs[1] > 0 else 1.0  # sideways towards the middle of the table, where there is room
        lifted = [obs[0], obs[1], grasp[2] + 0.10]
        aside = [obs[0], obs[1] + side * self.aside, grasp[2] + 0.10]
        down = [aside[0], aside[1], grasp[2] - 0.01]
        q_hover, reason = reach_ik(w, hover, orn, seed=w.robot.q(), q7=wrist_rest(psi), what="obstacle")
        if reason:
            return reason
        for pos, what in ((grasp, "obstacle"), (aside, "place for the obstacle")):
            if reach_ik(w, pos, orn, seed=q_hover, q7=wrist_rest(psi), what=what)[1]:
                return f"the {what} is out of reach"
        obstacle = w.obstacle

        def on_table(world):
            return world.normal_force(obstacle, world.table) > 0.3

        segs = [Do(lambda world: world.robot.grip(FINGER_OPEN))]
        segs += retreat_up(w, w.robot.ee()[1], hover[2], self.speed)
        return segs + [
            JointMove(q_hover, self.speed, "reach obstacle"),
            LinearMove(grasp, orn, 0.4 * self.speed, label="descend to obstacle"),
            Grip(0.0, min_time=0.2, max_time=2.0),
            Check(lambda world: state.object_grasped(world, obstacle) and "the obstacle slipped out of the fingers"),
            LinearMove(lifted, orn, 0.6 * self.speed, label="lift obstacle"),
            LinearMove(aside, orn, 0.6 * self.speed, label="carry obstacle"),
            LinearMove(down, orn, 0.3 * self.speed, until=on_table, label="put obstacle down"),
            Grip(FINGER_OPEN, min_time=0.2),
            LinearMove(lambda world: geom.add(world.robot.ee()[0], [0, 0, 0.10]), orn, 0.6 * self.speed,
                       label="retreat"),
            Check(state.obstacle_removed),
        ]

    def succeeded(self):
        board.publish(board.OBSTACLE_REMOVED, True)


RETREAT_MIN = 0.02        # m: the Idler's retreat rises at least this far
RETREAT_CLEARANCE = 0.02  # m: ... and then ends where an arm link comes this close to the table


def arm_clearance(world) -> float:
    """The smallest distance between the table and the arm's links (not the hand or fingers)."""
    return min(world.closest(world.robot.body, world.table, 0.05, link_a=link) for link in ARM)


class Idler(MotionSkill):
    """Back to rest: open the gripper, retreat straight up, go home.

    At home, or still tucked under the table (the thesis's start pose), it succeeds
    on its first tick. An arm partly under the table is first freed like
    FreeArmFromUnderneathTable does, never pulled up through the table top.
    """

    default_timeout = 20.0
    obstacle_guard = 0.003  # it may start right beside the obstacle (after a stopped reach)

    def done_already(self):
        w = self.world
        home = w.scene.robot.home
        if state.at_joints(w, home, 0.03) and min(w.robot.fingers()) > 0.035:
            return True
        return state.at_joints(w, w.scene.robot.tucked, 0.05)

    def plan(self):
        w = self.world
        if state.arm_blocked_by_table(w):
            return free_arm_segments(w, self.speed)
        ee, orn = w.robot.ee()
        segs = [Grip(FINGER_OPEN, min_time=0.1, max_time=1.0)]
        if ee[2] < w.table_top + 0.25:
            for up in (0.10, 0.07, 0.04):
                goal = [ee[0], ee[1], ee[2] + up]
                if reach_ik(w, goal, orn, seed=w.robot.q())[1] is None:
                    # Only a way clear of the table before the joint move home: near the edge
                    # of the arm's reach it may stop a few cm short, which is clear enough,
                    # and there the stretched arm lowers its upper links as the hand rises,
                    # so it ends the retreat once the hand is 2 cm up and an arm link is near
                    # the table's edge (the joint move home lifts them again).
                    def arm_near_table(world, start=ee[2]):
                        return (world.robot.ee()[0][2] - start >= RETREAT_MIN
                                and arm_clearance(world) < RETREAT_CLEARANCE)

                    segs.append(LinearMove(goal, orn, 0.6 * self.speed, until=arm_near_table, label="retreat",
                                           miss=0.03))
                    break
        segs.append(JointMove(list(w.scene.robot.home), self.speed, "home"))
        return segs

    def succeeded(self):
        board.publish(board.ARM_FREE, state.arm_free(self.world))
