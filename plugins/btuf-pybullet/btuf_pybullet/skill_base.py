"""What every skill shares: refuse unsafe starts, guard motions, time out, publish outcomes.

A skill's life: ``initialise`` checks its safety precondition and builds a plan
from the arm's current state; ``update`` runs one tick of that plan, failing on
a tripped proximity guard, a forbidden contact or a timeout; ``terminate`` holds
the arm still when the skill is pre-empted. Outcomes go to the blackboard.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from . import board
from .motion import Plan

GUARD_TABLE = 0.006     # m: stop when any link comes this close to the table top
GUARD_OBSTACLE = 0.01   # m: ... to the obstacle
GUARD_FLOOR = 0.01      # m: ... to the floor or the pedestal (links 2 and beyond)
NON_FINGER_LINKS = frozenset(range(0, 9))
LOW_LINKS = frozenset(range(2, 12))  # links 0 and 1 sit right on the pedestal


class MotionSkill(py_trees.behaviour.Behaviour):
    """Base class of the nine skills, and of other plugins' skills for this world.

    Public (``btuf_pybullet.api``, API 1): construct it as ``MotionSkill(world, speed=1.0,
    timeout=None, name=None)`` (``world``, ``speed``, ``timeout`` become attributes;
    ``default_timeout``, ``obstacle_guard`` and ``obstacle_links`` are class attributes
    to override), and override ``plan()`` (required), ``precondition()``,
    ``done_already()``, ``watch()``, ``guard()`` and ``succeeded()``. The base class then
    refuses unsafe starts, arms the proximity guard, fails on a forbidden contact or
    the timeout, holds the arm when pre-empted, and publishes the outcome on the
    blackboard as ``/btuf_pybullet/<ClassName>``. Do not override ``initialise``,
    ``update`` or ``terminate``.
    """

    default_timeout = 10.0
    obstacle_guard = GUARD_OBSTACLE
    obstacle_links = None  # robot links that must keep off the obstacle (None: all of them)

    def __init__(self, world, speed: float = 1.0, timeout: float | None = None, name: str | None = None):
        super().__init__(name=name or type(self).__name__)
        self.world = world
        self.speed = max(0.05, float(speed))
        self.timeout = float(timeout if timeout is not None else self.default_timeout)
        self._plan = None
        self._early = None

    # -- for subclasses ---------------------------------------------------
    def precondition(self):
        """None when it is safe to start, else the reason to refuse."""
        return None

    def done_already(self) -> bool:
        """True when the skill's goal holds already: it succeeds on its first tick."""
        return False

    def plan(self):
        """Segments from the current state, or a failure reason (str)."""
        raise NotImplementedError

    def watch(self):
        """Checked every tick while running: None, or a reason to fail."""
        return None

    def guard(self):
        """Proximity guard entries (body, distance, robot links or None for all, name)."""
        w = self.world
        entries = [
            (w.table, GUARD_TABLE, None, "table"),
            (w.plane, GUARD_FLOOR, LOW_LINKS, "floor"),
            (w.pedestal, GUARD_FLOOR, LOW_LINKS, "pedestal"),
        ]
        if w.obstacle is not None:
            entries.append((w.obstacle, self.obstacle_guard, self.obstacle_links, "obstacle"))
        return entries

    def succeeded(self):
        """Called once when the plan has finished; may publish, or return a reason to fail."""
        return None

    # -- py_trees ---------------------------------------------------------
    def initialise(self):
        self.t0 = self.world.time
        self._plan = None
        self._early = None
        reason = self.precondition()
        if reason:
            self._early = (Status.FAILURE, f"{self.name} refused to start: {reason}")
            return
        if self.done_already():
            self._early = (Status.SUCCESS, f"{self.name}: nothing to do")
            return
        segments = self.plan()
        if isinstance(segments, str):
            self._early = (Status.FAILURE, f"{self.name}: {segments}")
            return
        self._plan = Plan(segments)
        self.world.set_guard(self.guard())
        self.world.active_skill = self  # the arm is ours until another skill takes it

    def update(self):
        if self._early is not None:
            status, message = self._early
            if status == Status.SUCCESS:
                self.succeeded()
            return self._finish(status, message)
        w = self.world
        trip = w.guard_trip
        if trip is not None:
            return self._finish(
                Status.FAILURE,
                f"{self.name} stopped: link {trip.link} came within {max(trip.distance, 0) * 100:.1f} cm "
                f"of the {trip.name}",
            )
        forbidden = [(w.table, "table", None), (w.plane, "floor", None), (w.pedestal, "pedestal", None)]
        if w.obstacle is not None:
            forbidden.append((w.obstacle, "obstacle", self.obstacle_links))
        for body, label, links in forbidden:
            force = w.contact_force(body, links)
            if force is not None:
                w.robot.hold()
                message = f"{self.name} stopped: the robot touched the {label} ({force:.1f} N)"
                return self._finish(Status.FAILURE, message)
        if w.time - self.t0 > self.timeout:
            w.robot.hold()
            return self._finish(Status.FAILURE, f"{self.name} timed out after {self.timeout:g} s")
        reason = self.watch()
        if reason:
            w.robot.hold()
            return self._finish(Status.FAILURE, f"{self.name} failed: {reason}")
        result = self._plan.update(w)
        if result is None:
            self.feedback_message = "running"
            return Status.RUNNING
        if result is not True:
            w.robot.hold()
            return self._finish(Status.FAILURE, f"{self.name} failed: {result}")
        reason = self.succeeded()
        if reason:
            return self._finish(Status.FAILURE, f"{self.name} failed: {reason}")
        return self._finish(Status.SUCCESS, f"{self.name} succeeded")

    def terminate(self, new_status):
        w = self.world
        if getattr(w, "active_skill", None) is self:  # a skill that took over keeps its guard and targets
            w.set_guard(None)
            w.active_skill = None
            if new_status == Status.INVALID and self._plan is not None:
                w.robot.hold()  # pre-empted: stop where we are
        self._plan = None

    def _finish(self, status, message):
        self.feedback_message = message
        board.publish(type(self).__name__, "SUCCESS" if status == Status.SUCCESS else "FAILURE")
        return status

