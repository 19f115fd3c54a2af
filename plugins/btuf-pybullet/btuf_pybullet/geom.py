"""Small pure-Python vector and quaternion helpers (x, y, z, w like PyBullet).

Kept free of numpy so that the math skills do per tick stays cheap and readable.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

from __future__ import annotations

import math


def sub(a, b):
    """a - b (3-vectors)."""
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def add(a, b):
    """a + b (3-vectors)."""
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def scale(a, s):
    """a * s (3-vectors)."""
    return [a[0] * s, a[1] * s, a[2] * s]


def dot(a, b):
    """The dot product."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def norm(a):
    """The length of a."""
    return math.sqrt(dot(a, a))


def hdist(a, b):
    """Horizontal distance between two points."""
    return math.hypot(a[0] - b[0], a[1] - b[1])


def qmul(a, b):
    """The quaternion product a * b (rotate by b, then by a)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]


def qconj(q):
    """The inverse of a unit quaternion."""
    return [-q[0], -q[1], -q[2], q[3]]


def qaxis(axis, angle):
    """The rotation by ``angle`` rad about the unit vector ``axis``."""
    s = math.sin(angle / 2.0)
    return [axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle / 2.0)]


def rotate(q, v):
    """Rotate vector v by quaternion q."""
    r = qmul(qmul(q, [v[0], v[1], v[2], 0.0]), qconj(q))
    return r[:3]


def top_down(psi):
    """Orientation of a hand pointing straight down, yawed by psi: Euler (pi, 0, psi)."""
    return qmul(qaxis((0.0, 0.0, 1.0), psi), [1.0, 0.0, 0.0, 0.0])


def yaw_of(q):
    """Yaw of the body's x axis in the world."""
    x = rotate(q, (1.0, 0.0, 0.0))
    return math.atan2(x[1], x[0])


def wrap(angle, period):
    """Wrap an angle into [-period/2, period/2)."""
    return (angle + period / 2.0) % period - period / 2.0


def angle_between(q1, q2):
    """Rotation angle between two orientations."""
    d = abs(sum(a * b for a, b in zip(q1, q2)))
    return 2.0 * math.acos(min(1.0, d))


def rotation_vector(q):
    """Axis times angle (the shorter way round) of a unit quaternion."""
    x, y, z, w = q
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return [2.0 * x, 2.0 * y, 2.0 * z]
    k = 2.0 * math.atan2(s, w) / s
    return [x * k, y * k, z * k]


def min_jerk(s):
    """Smooth 0..1 profile with zero velocity and acceleration at both ends."""
    s = min(1.0, max(0.0, s))
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
