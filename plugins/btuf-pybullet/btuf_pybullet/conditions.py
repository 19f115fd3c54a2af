"""The six conditions: one tick, SUCCESS or FAILURE, decided from physics (and history).

Each is a thin Behaviour around a predicate in state.py; on FAILURE the
feedback message says why, so btuf can report it.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from . import handling, state


class WorldCondition(py_trees.behaviour.Behaviour):
    """A check of world state in one tick: subclasses define ``test()``, which returns None
    when the condition holds and otherwise the reason why not (the feedback message).

    Public (``btuf_pybullet.api``, API 1): ``WorldCondition(world, name=None)``,
    ``world``, ``test()``.
    """

    def __init__(self, world, name=None):
        super().__init__(name=name or type(self).__name__)
        self.world = world

    def test(self):
        raise NotImplementedError

    def update(self):
        reason = self.test()
        if reason is None:
            self.feedback_message = "yes"
            return Status.SUCCESS
        self.feedback_message = reason
        return Status.FAILURE


class ObstacleRemoved(WorldCondition):
    """No obstacle, or it stands at least 11 cm from the object and the robot is away from it."""

    def test(self):
        return state.obstacle_removed(self.world)


class ObjectReachedWithArm(WorldCondition):
    """The gripper points down around the object's centre, open or holding it."""

    def test(self):
        return state.object_reached(self.world)


class ObjectGraspedWithGripper(WorldCondition):
    """Both fingers press on the object with more than 1 N."""

    def test(self):
        return state.object_grasped(self.world)


class ObjectLiftedFromTable(WorldCondition):
    """The object is grasped and its bottom is at least 5 cm (``state.LIFTED``) above the table."""

    def test(self):
        return state.object_lifted(self.world)


class ObjectInspectedWhileLiftedFromTable(WorldCondition):
    """History: since the last grasp, the object was held lifted in the inspection camera's
    view for long enough and turned three faces to it (handling.py)."""

    def test(self):
        return handling.object_inspected(self.world)


class ObjectPlacedOnTable(WorldCondition):
    """History and state: the object was put down on the table and let go, and rests there (handling.py)."""

    def test(self):
        return handling.object_placed(self.world)


class ArmBlockedByTable(WorldCondition):
    """The arm (a link from the elbow on) is below the table top, under or next to it."""

    def test(self):
        reason = state.arm_blocked_by_table(self.world)
        return "the arm is free" if reason is None else None
