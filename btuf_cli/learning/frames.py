"""The frames a primitive lives in: the world, or a body's upright frame.

A body's frame is its position and its yaw (the rotation about the vertical): objects
rest upright on the table, so a motion taught relative to one follows it when it is
moved or turned on the table. Quaternions are (x, y, z, w), as PyBullet has them.
"""

from __future__ import annotations

import math

FRAMES = ("object", "world")


def _qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz]


def yaw(q) -> float:
    """The yaw of a quaternion's x axis in the world."""
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _yaw_q(angle):
    return [0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]


def into(reference, position, orientation):
    """A world pose expressed in the upright frame of ``reference`` ({"position", "orientation"})."""
    if reference is None:
        return list(position), list(orientation)
    a = yaw(reference["orientation"])
    dx, dy, dz = (p - r for p, r in zip(position, reference["position"]))
    c, s = math.cos(a), math.sin(a)
    return [c * dx + s * dy, -s * dx + c * dy, dz], _qmul(_yaw_q(-a), orientation)


def out_of(reference, position, orientation):
    """A pose in the upright frame of ``reference`` expressed in the world (``into`` undone)."""
    if reference is None:
        return list(position), list(orientation)
    a = yaw(reference["orientation"])
    c, s = math.cos(a), math.sin(a)
    x, y, z = position
    r = reference["position"]
    return [r[0] + c * x - s * y, r[1] + s * x + c * y, r[2] + z], _qmul(_yaw_q(a), orientation)
