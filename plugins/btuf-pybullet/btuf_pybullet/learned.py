"""Learned skills in this world: a movement primitive executed one step per tick, and the
samples a demonstration is recorded from.

Built on the public skill API only (``btuf_pybullet.api``), as another plugin's skill
would be: a :class:`LearnedSkill` is a ``MotionSkill``, so it refuses unsafe starts,
stops before a forbidden contact, times out and publishes its outcome like the nine
hand-written skills. Each tick the primitive gives the hand's next pose, which inverse
kinematics turns into joint targets; at the end the hand settles on the goal.
"""

from __future__ import annotations

from btuf_cli.learning import frames
from btuf_cli.learning.primitive import Stepper, wxyz, xyzw

from . import api

SETTLE = 1.5       # s allowed after the primitive's time to settle on its goal
TOLERANCE = 0.004  # m: the hand is on the goal
MISS = 0.01        # m: after SETTLE a miss this small still counts
ARM_LINKS = frozenset(range(0, 8))  # the arm up to the flange: the hand (8) and fingers are not among them

#: The facts this world can check, by name (a predicate: None when the fact holds).
PREDICATES = {
    # arm_blocked_by_table is None when the arm is free: the reason the arm is blocked
    "ArmBlockedByTable": lambda world: "the arm is free" if api.arm_blocked_by_table(world) is None else None,
    "ObstacleRemoved": api.obstacle_removed,
    "ObjectReachedWithArm": api.object_reached,
    "ObjectGraspedWithGripper": api.object_grasped,
    "ObjectLiftedFromTable": api.object_lifted,
    "ObjectInspectedWhileLiftedFromTable": api.object_inspected,
    "ObjectPlacedOnTable": api.object_placed,
}


def fact_fails(world, fact: str):
    """None when ``fact`` (``X`` or ``!X``) holds or cannot be checked here, else why not."""
    name = fact.lstrip("!")
    test = PREDICATES.get(name)
    if test is None:
        return None
    reason = test(world)
    if fact.startswith("!"):
        return None if reason is not None else f"{name} holds"
    return None if reason is None else f"{name} does not hold: {reason}"


def reference(world, doc):
    """The pose the primitive's frame is attached to now (None: the world frame)."""
    if doc["frame"] != "object":
        return None
    body = {"object": world.object, "obstacle": world.obstacle}.get(doc["body"])
    if body is None:
        return "missing"
    pos, orn = world.object_pose(body)
    return {"position": pos, "orientation": orn}


class PrimitiveMove(api.Segment):
    """The primitive from where the hand is now to its goal, one DMP step per tick, with
    the gripper's events at their times; then settle on the goal."""

    def __init__(self, doc, speed=1.0, label="primitive"):
        self.doc = doc
        self.speed = speed
        self.label = label

    def start(self, world):
        doc, robot = self.doc, world.robot
        self.ref = reference(world, doc)
        ee, orn = robot.ee()
        pos, q = frames.into(self.ref, ee, orn)
        self.stepper = Stepper(doc["primitive"], world.tick_period, pos + wxyz(q), speed=self.speed)
        self.duration = self.stepper.duration
        self.events = sorted(((e["t"] / self.speed, e["action"]) for e in doc.get("gripper", {}).get("events", [])))
        self.seed = robot.q()
        self.t0 = world.time
        goal = [float(v) for v in self.stepper.goal]
        self.goal_pos, self.goal_orn = frames.out_of(self.ref, goal[:3], xyzw(goal[3:]))

    def _grip(self, world, t):
        while self.events and self.events[0][0] <= t + 1e-9:
            _, action = self.events.pop(0)
            world.robot.grip(api.FINGER_OPEN if action == "open" else 0.0)

    def update(self, world):
        robot = world.robot
        t = world.time - self.t0
        self._grip(world, t)
        if t < self.duration:
            y = self.stepper.step()
            pos, orn = frames.out_of(self.ref, y[:3], xyzw(y[3:]))
        else:
            pos, orn = self.goal_pos, self.goal_orn
        q, _ = robot.ik_local(pos, orn, self.seed)
        self.seed = q
        robot.command(q)
        if t < self.duration:
            return api.RUNNING
        err = api.norm(api.sub(robot.ee()[0], self.goal_pos))
        if err < TOLERANCE:
            return True
        if t > self.duration + SETTLE:
            if err < MISS:
                return True
            return f"{self.label}: the hand did not reach the primitive's goal ({err * 100:.1f} cm off)"
        return api.RUNNING


class LearnedSkill(api.MotionSkill):
    """A skill taught by demonstration (a learned-skill file's data), guarded like every skill."""

    def __init__(self, world, doc, speed=1.0, timeout=None, name=None):
        self.default_timeout = 2 * doc["primitive"]["execution_time"] + 10.0
        super().__init__(world, speed, timeout, name or doc["name"])
        self.doc = doc
        if doc["frame"] == "object" and doc.get("body") == "obstacle":
            # taught relative to the obstacle, it may push it: the hand and the fingers may
            # touch it, the arm must keep off it as always
            self.obstacle_guard = 0.003
            self.obstacle_links = ARM_LINKS

    def precondition(self):
        if reference(self.world, self.doc) == "missing":
            return f"there is no {self.doc['body']} in this world to move relative to"
        for fact in self.doc.get("requires", ()):
            reason = fact_fails(self.world, fact)
            if reason:
                return reason
        return None

    def done_already(self):
        achieves = self.doc.get("achieves", ())
        known = [f for f in achieves if f.lstrip("!") in PREDICATES]
        return bool(known) and all(fact_fails(self.world, f) is None for f in known)

    def plan(self):
        return [PrimitiveMove(self.doc, self.speed)]

    def succeeded(self):
        for fact in self.doc.get("achieves", ()):
            reason = fact_fails(self.world, fact)
            if reason:
                return reason
        return None


def sample(world) -> dict:
    """One sample of a demonstration: the hand's pose, the gripper's opening, the joints, and
    the conditions that hold (the facts timeline)."""
    robot = world.robot
    pos, orn = robot.ee()
    f = robot.fingers()
    return {"t": world.time, "position": list(pos), "orientation": list(orn), "gripper": f[0] + f[1],
            "joints": list(robot.q()), "facts": facts(world)}


def facts(world) -> list[str]:
    """The conditions that hold now, measured from the world (sorted names)."""
    return sorted(name for name, test in PREDICATES.items() if test(world) is None)


def bodies(world) -> dict:
    """The free bodies' poses (a demonstration's start)."""
    out = {}
    for name, body in (("object", world.object), ("obstacle", world.obstacle)):
        if body is not None:
            pos, orn = world.object_pose(body)
            out[name] = {"position": list(pos), "orientation": list(orn)}
    return out


def _joints_of(world, sample, seed):
    """The arm's joint targets for a sample: its joints, or inverse kinematics of its hand pose."""
    if len(sample["joints"]) == 7:
        return list(sample["joints"])
    q, _ = world.robot.ik_local(sample["position"], sample["orientation"], seed)
    return q


def replay_start(world, sample) -> None:
    """Put the arm where a replayed demonstration begins (``btuf demo facts``)."""
    robot = world.robot
    home = list(world.scene.robot.home)  # a comfortable arm for a hand pose alone: the skills' start
    q = sample["joints"] if len(sample["joints"]) == 7 else robot.ik(sample["position"], sample["orientation"],
                                                                      seed=home)[0]
    robot.place_joints(q, min(api.FINGER_OPEN, sample["gripper"] / 2))
    world.replay_seed = list(q)


def replay(world, sample, gripper: str) -> None:
    """Before the ticks up to a sample: its joint targets, and the gripper open or closing."""
    q = _joints_of(world, sample, world.replay_seed)
    world.replay_seed = q
    world.robot.command(q)
    world.robot.grip(api.FINGER_OPEN if gripper == "open" else 0.0)
