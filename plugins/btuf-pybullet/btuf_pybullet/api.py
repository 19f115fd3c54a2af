"""The public API for skills and conditions of other plugins in btuf's PyBullet world.

A skill for this world is a py_trees behaviour that btuf builds as
``factory(world, **params)`` when a run starts. This module holds everything it
needs: the world and the robot it receives, the base classes that make a skill or a
condition behave like the shipped ones, the motion segments, the state predicates and
the geometry helpers. The plugin's README has the tutorial ("A new skill for the
PyBullet world") and the conventions (frames, the hand's yaw, tolerances).

Import it from the module that holds your behaviours, never from the module that
registers them: it loads PyBullet, numpy and py_trees, which listing skills and
editing trees must not pay for.

Stability (``API_VERSION``, semantic versioning, apart from the distribution's own
version): everything in ``__all__`` and every member that the docstrings of
:class:`World`, :class:`Panda`, :class:`MotionSkill` and :class:`WorldCondition` name
as public keeps its name, its parameters and its meaning for as long as the major
version stays 1. A 1.x release may add names, members and parameters with defaults.
What may change in any release: the values of the tuned numbers (the constants here
are today's values: read them, do not copy them), how many ticks a motion takes, the
wording of failure reasons (do not parse them), and everything that is not named
here — every other module of ``btuf_pybullet`` (``world``, ``robot``, ``skills``,
``motion``, …) is internal, and so is any member that starts with ``_`` or is not
listed. Removing or changing anything listed makes API 2.0.
"""

from __future__ import annotations

from .board import publish, read
from .conditions import WorldCondition
from .geom import add, dot, hdist, norm, qaxis, qconj, qmul, rotate, scale, sub, top_down, wrap, yaw_of
from .handling import object_inspected, object_placed
from .motion import RUNNING, Check, Do, Grip, JointMove, LinearMove, Plan, Segment, Wait
from .robot import FINGER_OPEN, Panda
from .skill_base import GUARD_FLOOR, GUARD_OBSTACLE, GUARD_TABLE, NON_FINGER_LINKS, MotionSkill
from .skills import IK_TOLERANCE, grasp_yaw, reach_ik, retreat_up, wrist_rest
from .state import (
    GRASP_FORCE,
    LIFTED,
    arm_blocked_by_table,
    arm_free,
    at_joints,
    faces_towards,
    object_bottom,
    object_grasped,
    object_lifted,
    object_reached,
    obstacle_removed,
    resting_on_table,
)
from .world import World

#: The version of this API (see the module's docstring for what it promises).
API_VERSION = "1.2"

__all__ = [
    "API_VERSION",
    # the world and the robot a factory receives
    "World",
    "Panda",
    # base classes: refusal, guards, timeout and blackboard outcomes for free
    "MotionSkill",
    "WorldCondition",
    # motion segments, the pieces of a skill's plan
    "Segment",
    "JointMove",
    "LinearMove",
    "Grip",
    "Wait",
    "Check",
    "Do",
    "Plan",
    "RUNNING",
    # state predicates: None when the fact holds, else the reason why not
    "arm_blocked_by_table",
    "arm_free",
    "object_grasped",
    "object_lifted",
    "object_reached",
    "object_bottom",
    "object_placed",
    "object_inspected",
    "obstacle_removed",
    "resting_on_table",
    "faces_towards",
    "at_joints",
    # reaching: IK with a rest posture, the hand's yaw
    "reach_ik",
    "retreat_up",
    "grasp_yaw",
    "wrist_rest",
    # geometry (lists of x, y, z; quaternions x, y, z, w as PyBullet)
    "top_down",
    "yaw_of",
    "add",
    "sub",
    "scale",
    "dot",
    "norm",
    "hdist",
    "rotate",
    "qmul",
    "qconj",
    "qaxis",
    "wrap",
    # the blackboard, under /btuf_pybullet/ (cleared by every reset)
    "publish",
    "read",
    # today's values of the tuned numbers
    "FINGER_OPEN",
    "IK_TOLERANCE",
    "GUARD_TABLE",
    "GUARD_OBSTACLE",
    "GUARD_FLOOR",
    "NON_FINGER_LINKS",
    "GRASP_FORCE",
    "LIFTED",
]
