"""Non-blocking motion segments: each tick a segment sets targets and says whether it is done.

A skill's plan is a list of segments built from the arm's *current* state, so a
re-ticked skill continues from where it is instead of restarting from rest.
Segments never step the simulation; the engine does, between ticks.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

from __future__ import annotations

from . import geom

RUNNING = None  # a segment's update returns None while running, True when done, or a failure reason

JOINT_SPEED = 2.0    # rad/s peak joint speed at speed scale 1
LINEAR_SPEED = 0.25  # m/s peak Cartesian speed at speed scale 1
SETTLE_TIME = 1.5    # s allowed after the trajectory to come to rest


class Segment:
    """One piece of a plan: ``start(world)`` runs on its first tick, then ``update(world)``
    every tick returns RUNNING (None) while it works, True when done, or a failure reason
    (a str). Subclass it for a motion of your own; never step the world."""

    #: After SETTLE_TIME, a miss smaller than this still counts as arrived (m).
    miss = 0.01

    def start(self, world):
        pass

    def update(self, world):
        return True

    def _settled(self, t, reached: bool, err: float, what: str):
        """After the trajectory (``t >= duration``): done once ``reached``; after SETTLE_TIME
        a miss below ``miss`` still counts, a larger one fails with how far off it is."""
        if reached:
            return True
        if t > self.duration + SETTLE_TIME:
            if err < self.miss:
                return True
            return f"{self.label}: {what} did not reach its target ({err * 100:.1f} cm off)"
        return RUNNING


def _given(spec, world) -> list:
    """A segment's target: given as a list, or as a callable(world) that works it out
    when the segment starts (where the object is then, say)."""
    return spec(world) if callable(spec) else list(spec)


class JointMove(Segment):
    """Smooth joint-space motion to ``q_goal`` (a list, or a callable(world) giving one)."""

    def __init__(self, q_goal, speed=1.0, label="move"):
        self.q_goal_spec = q_goal
        self.speed = speed
        self.label = label

    def start(self, world):
        robot = world.robot
        self.q_goal = _given(self.q_goal_spec, world)
        self.q0 = robot.q()
        span = max(abs(g - s) for g, s in zip(self.q_goal, self.q0))
        self.duration = max(0.3, 1.875 * span / (JOINT_SPEED * self.speed))
        self.t0 = world.time
        self.ee_goal = robot.fk(self.q_goal)[0]

    def update(self, world):
        robot = world.robot
        t = world.time - self.t0
        s = geom.min_jerk(t / self.duration)
        robot.command([a + s * (b - a) for a, b in zip(self.q0, self.q_goal)])
        if t < self.duration:
            return RUNNING
        joint_err = max(abs(a - b) for a, b in zip(robot.q(), self.q_goal))
        ee_err = geom.norm(geom.sub(robot.ee()[0], self.ee_goal))
        return self._settled(t, joint_err < 0.01 or ee_err < 0.004, ee_err, "the arm")


class LinearMove(Segment):
    """Straight-line end-effector motion at a fixed orientation, IK every tick.

    ``until(world)`` may end the motion early (e.g. on contact); the arm then holds.
    """

    def __init__(self, goal, orn, speed=1.0, until=None, label="move", tolerance=0.003, miss=0.01):
        self.goal_spec = goal
        self.orn_spec = orn
        self.speed = speed
        self.until = until
        self.label = label
        self.tolerance = tolerance
        self.miss = miss

    def start(self, world):
        robot = world.robot
        self.goal = _given(self.goal_spec, world)
        self.orn = _given(self.orn_spec, world)
        self.p0 = robot.ee()[0]
        self.seed = robot.q()
        dist = geom.norm(geom.sub(self.goal, self.p0))
        self.duration = max(0.2, 1.875 * dist / (LINEAR_SPEED * self.speed))
        self.t0 = world.time

    def update(self, world):
        robot = world.robot
        if self.until is not None and self.until(world):
            robot.hold()
            return True
        t = world.time - self.t0
        s = geom.min_jerk(t / self.duration)
        pos = geom.add(self.p0, geom.scale(geom.sub(self.goal, self.p0), s))
        q, _ = robot.ik_local(pos, self.orn, self.seed)
        self.seed = q
        robot.command(q)
        if t < self.duration:
            return RUNNING
        err = geom.norm(geom.sub(robot.ee()[0], self.goal))
        return self._settled(t, err < self.tolerance, err, "the hand")


class Grip(Segment):
    """Open or close the fingers and wait until they stop moving."""

    def __init__(self, width, min_time=0.15, max_time=1.5):
        self.width = width
        self.min_time = min_time
        self.max_time = max_time

    def start(self, world):
        world.robot.grip(self.width)
        self.t0 = world.time

    def update(self, world):
        t = world.time - self.t0
        if t < self.min_time:
            return RUNNING
        f = world.robot.fingers()
        at_target = abs(f[0] - self.width) < 0.001 and abs(f[1] - self.width) < 0.001
        if at_target or world.robot.finger_speed() < 0.002 or t > self.max_time:
            return True
        return RUNNING


class Wait(Segment):
    """Let the world settle for a while (the arm holds its last targets)."""

    def __init__(self, duration):
        self.duration = duration

    def start(self, world):
        self.t0 = world.time

    def update(self, world):
        return True if world.time - self.t0 >= self.duration else RUNNING


def lies_still(world, body, speed=0.02, spin=0.1) -> bool:
    """Whether ``body`` moves slower than ``speed`` (m/s) and turns slower than ``spin``
    (rad/s): a cube toppling over an edge turns while its centre hardly moves."""
    return world.body_speed(body) < speed and world.body_spin(body) < spin


class Settle(Segment):
    """Wait until a body has lain still for ``hold`` seconds (it was knocked, or slid out of
    the fingers): a plan made while it moves would aim where it no longer is, and a cube
    rocking on an edge stops for an instant at the top of each swing. Fails after ``max_time``."""

    def __init__(self, body, hold=0.2, max_time=3.0):
        self.body, self.hold, self.max_time = body, hold, max_time

    def start(self, world):
        self.t0 = world.time
        self.still_since = None

    def update(self, world):
        if not lies_still(world, self.body):
            self.still_since = None
        elif self.still_since is None:
            self.still_since = world.time
        elif world.time - self.still_since >= self.hold - 1e-9:
            return True
        if world.time - self.t0 > self.max_time:
            return f"it was still moving after {self.max_time:g} s"
        return RUNNING


class Then(Segment):
    """The rest of a plan, made when this segment starts: ``make(world)`` returns segments
    or a failure reason (for plans that need the world as it will be, not as it is)."""

    def __init__(self, make):
        self.make = make

    def start(self, world):
        made = self.make(world)
        self.plan = made if isinstance(made, str) else Plan(made)

    def update(self, world):
        return self.plan if isinstance(self.plan, str) else self.plan.update(world)


class Check(Segment):
    """Fail the plan with a reason unless ``test(world)`` returns None."""

    def __init__(self, test):
        self.test = test

    def update(self, world):
        reason = self.test(world)
        return True if reason is None else reason


class Do(Segment):
    """Run a side effect (e.g. record a position) once, at this point of the plan."""

    def __init__(self, action):
        self.action = action

    def update(self, world):
        self.action(world)
        return True


class Plan:
    """Run segments in order; ``update`` returns RUNNING, True (all done) or a failure reason."""

    def __init__(self, segments):
        self.segments = list(segments)
        self.index = 0
        self.started = False

    def update(self, world):
        while self.index < len(self.segments):
            seg = self.segments[self.index]
            if not self.started:
                seg.start(world)
                self.started = True
            result = seg.update(world)
            if result is RUNNING:
                return RUNNING
            if result is not True:
                return result
            self.index += 1
            self.started = False
        return True
