"""Facts about the physical world, shared by conditions and by skills' safety checks.

Each predicate returns ``None`` when the fact holds and a short human reason when
it does not, so a condition or a refusing skill can say *why*.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

from __future__ import annotations

import math

from . import geom
from .robot import FINGERS, HAND

BLOCK_LINKS = range(3, 11)   # links that can end up under the table top (elbow .. fingers)
TABLE_CLEARANCE = 0.02       # a link whose top is this close to the table top counts as "under"
FOOTPRINT_MARGIN = 0.15
GRASP_FORCE = 1.0            # N on each finger for a grasp
LIFTED = 0.05                # m between the object's bottom and the table top
FACES = ("+x", "-x", "+y", "-y", "+z", "-z")
_AXES = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


def arm_blocked_by_table(world):
    """None when the arm is free; a reason when a link is below the table top next to or under it."""
    top = world.table_top + TABLE_CLEARANCE
    x0, x1, y0, y1 = world.table_footprint
    m = FOOTPRINT_MARGIN
    for link in BLOCK_LINKS:
        lo, hi = world.robot.link_aabb(link)
        if hi[2] >= top:
            continue
        if link == HAND:
            return "the hand is below the table top"
        if hi[0] > x0 - m and lo[0] < x1 + m and hi[1] > y0 - m and lo[1] < y1 + m:
            return "the arm is under the table top"
    return None


def arm_free(world) -> bool:
    """Whether no part of the arm is under the table top (see arm_blocked_by_table)."""
    return arm_blocked_by_table(world) is None


def object_grasped(world, body=None):
    """None when both fingers press on the body with more than GRASP_FORCE."""
    body = world.object if body is None else body
    if body is None:
        return "there is nothing to grasp"
    forces = [world.normal_force(world.robot.body, body, link) for link in FINGERS]
    if min(forces) > GRASP_FORCE:
        return None
    if sum(world.robot.fingers()) < 0.004:
        return "the fingers are closed on nothing"
    return "the object is not held between both fingers"


def object_bottom(world) -> float:
    """z of the cube's bottom face (m)."""
    return world.object_pose()[0][2] - world.object_size / 2


def object_lifted(world):
    """None when the cube is grasped and its bottom is at least LIFTED above the table."""
    if object_grasped(world) is not None:
        return "the object is not grasped"
    height = object_bottom(world) - world.table_top
    if height < LIFTED:
        return f"the object is only {height * 100:.1f} cm above the table"
    return None


def object_reached(world):
    """None when the gripper points down around the object's centre, its fingers open or
    holding it: closing them on the object leaves it reached (a grasp reaches nothing new)."""
    ee, _ = world.robot.ee()
    obj, _ = world.object_pose()
    h = geom.hdist(ee, obj)
    if h > 0.012:
        return f"the gripper is {h * 100:.1f} cm beside the object"
    if abs(ee[2] - obj[2]) > 0.015:
        return f"the gripper is {abs(ee[2] - obj[2]) * 100:.1f} cm above or below the object's centre"
    if not world.robot.pointing_down():
        return "the gripper does not point down"
    if min(world.robot.fingers()) < 0.03 and object_grasped(world) is not None:
        return "the fingers are neither open nor holding the object"
    return None


def resting_on_table(world, body, size_z):
    """None when ``body`` lies still on a face on the table top, untouched by the robot."""
    pos, orn = world.object_pose(body)
    if world.normal_force(body, world.table) < 0.5:
        return "it does not rest on the table"
    if abs(pos[2] - (world.table_top + size_z / 2)) > 0.006:
        return "it does not lie flat on the table"
    if world.normal_force(world.robot.body, body) > 0.0:
        return "the robot still touches it"
    if world.body_speed(body) > 0.02:
        return "it is still moving"
    return None


def faces_towards(world, point, cos_limit=math.cos(math.radians(63))) -> list[str]:
    """Object faces whose outward normal points towards ``point``."""
    pos, orn = world.object_pose()
    view = geom.sub(point, pos)
    n = geom.norm(view)
    view = geom.scale(view, 1.0 / n) if n > 0 else view
    return [name for name, axis in zip(FACES, _AXES) if geom.dot(geom.rotate(orn, axis), view) > cos_limit]


def obstacle_removed(world):
    """None when there is no obstacle, or it stands well away from the object and the robot."""
    if world.obstacle is None:
        return None
    obs, _ = world.object_pose(world.obstacle)
    obj, _ = world.object_pose()
    d = geom.hdist(obs, obj)
    if d < 0.11:
        return f"the obstacle is {d * 100:.0f} cm from the object"
    if world.closest(world.robot.body, world.obstacle, 0.02) < 0.02:
        return "the robot is still at the obstacle"
    return None


def at_joints(world, q, tolerance) -> bool:
    """Whether every arm joint is within ``tolerance`` rad of ``q``."""
    return max(abs(a - b) for a, b in zip(world.robot.q(), q)) < tolerance
