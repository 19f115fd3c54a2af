"""btuf hook implementations: what this plugin offers, registered without importing physics.

Only btuf_cli.api and the standard library are imported here; every factory is a
lazy ``"module:attribute"`` string, so `btuf` can list skills or edit a tree
without loading pybullet, numpy or py_trees.
"""

from __future__ import annotations

import os

from btuf_cli.api import Condition, Param, Scene, Simulator, Skill, hookimpl

SIM = ("pybullet",)
_HERE = os.path.dirname(os.path.abspath(__file__))


def _common(timeout: float) -> tuple[Param, ...]:
    return (
        Param("speed", float, 1.0, "motion speed scale (1.0 = normal)", min=0.05),
        Param("timeout", float, timeout, "give up after this many simulated seconds"),
    )


def _skill(name, description, timeout, extra=(), **facts):
    return Skill(
        name=name,
        description=description,
        factory=f"btuf_pybullet.skills:{name}",
        params=_common(timeout) + tuple(extra),
        simulators=SIM,
        **facts,
    )


def _place_offsets(dx: float) -> tuple[Param, ...]:
    return (Param("dx", float, dx, "offset from the pick position, away from the robot (m)",
                  shown="btuf_pybullet.shown:place_dx"),
            Param("dy", float, 0.0, "sideways offset from the pick position (m)", shown="btuf_pybullet.shown:place_dy"))


# skips_when_achieved: the skills whose done_already() is their goal succeed at once where it
# holds (Inspect and the Places always act; the Idler achieves nothing and always may undo).
SKILLS = (
    _skill("FreeArmFromUnderneathTable", "Swing the tucked arm out from under the table and unfold it to home.",
           15.0, achieves=("!ArmBlockedByTable",), skips_when_achieved=True),
    _skill("ReachObjectWithArm", "Move the open gripper above the object and down around it.", 10.0,
           (Param("hover", float, 0.12, "height above the object before the final descent (m)", min=0.0),),
           requires=("!ArmBlockedByTable", "ObstacleRemoved"), achieves=("ObjectReachedWithArm",),
           skips_when_achieved=True),
    _skill("GraspObjectWithGripper", "Close the fingers on the object; fails when they close on nothing.", 4.0,
           requires=("ObjectReachedWithArm",), achieves=("ObjectGraspedWithGripper",),
           # a new grasp picks the cube up off wherever it was put and starts a new inspection
           violates=("ObjectPlacedOnTable", "ObjectInspectedWhileLiftedFromTable"), skips_when_achieved=True),
    _skill("LiftObjectFromTableWithArm", "Lift the grasped object straight up from the table.", 6.0,
           (Param("height", float, 0.15, "lift the object's bottom this far above the table (m)", min=0.0,
                  shown="btuf_pybullet.shown:lift_height"),),
           requires=("ObjectGraspedWithGripper",), achieves=("ObjectLiftedFromTable",), skips_when_achieved=True),
    _skill("InspectObjectWhileLiftedFromTable", "Turn and tilt the lifted object in front of the inspection camera.",
           25.0, requires=("ObjectGraspedWithGripper", "ObjectLiftedFromTable"),
           achieves=("ObjectInspectedWhileLiftedFromTable",)),
    _skill("PlaceObjectOnTable", "Put the held object back where it was picked, let go, retreat upwards.", 15.0,
           _place_offsets(0.0),
           requires=("ObjectGraspedWithGripper",), achieves=("ObjectPlacedOnTable",),
           violates=("ObjectGraspedWithGripper", "ObjectLiftedFromTable", "ObjectReachedWithArm")),
    _skill("PlaceObjectFurtherAwayOnTable", "Put the held object down 10 cm further from the robot, let go, retreat.",
           15.0,
           _place_offsets(0.10),
           requires=("ObjectGraspedWithGripper",), achieves=("ObjectPlacedOnTable",),
           violates=("ObjectGraspedWithGripper", "ObjectLiftedFromTable", "ObjectReachedWithArm")),
    _skill("RemoveObstacleWithGripper", "Grasp the obstacle, carry it aside and put it down; at once if none.", 30.0,
           (Param("aside", float, 0.25, "how far sideways to carry the obstacle (m)"),),
           requires=("!ArmBlockedByTable",), achieves=("ObstacleRemoved",),
           violates=("ObjectReachedWithArm",), skips_when_achieved=True),
    _skill("Idler", "Back to rest: open the gripper, retreat upwards, go home (at once if at rest).", 20.0,
           violates=("ObjectReachedWithArm", "ObjectGraspedWithGripper", "ObjectLiftedFromTable")),
)

CONDITIONS = tuple(
    Condition(name=name, description=description, factory=f"btuf_pybullet.conditions:{name}", simulators=SIM)
    for name, description in (
        ("ObstacleRemoved", "No obstacle, or it stands at least 11 cm from the object, away from the robot."),
        ("ObjectReachedWithArm", "The gripper points down around the object's centre, open or holding it."),
        ("ObjectGraspedWithGripper", "Both fingers press on the object with more than 1 N."),
        ("ObjectLiftedFromTable", "The object is grasped and its bottom is at least 5 cm above the table."),
        ("ObjectInspectedWhileLiftedFromTable", "Since the last grasp, held lifted in the camera's view for 1.5 s "
                                                "and turned three faces to it."),
        ("ObjectPlacedOnTable", "The object was put down on the table and let go, and rests there."),
        ("ArmBlockedByTable", "Part of the arm is below the table top, under or next to it."),
    )
)


@hookimpl
def btuf_register_skills(register):
    for skill in SKILLS:
        register(skill)


@hookimpl
def btuf_register_conditions(register):
    for condition in CONDITIONS:
        register(condition)


@hookimpl
def btuf_register_simulators(register):
    register(Simulator(
        name="pybullet",
        description="PyBullet physics: a Franka Panda, a table and a cube (30 Hz ticks, 240 Hz physics).",
        factory="btuf_pybullet.world:World",
        # Whatever the scene, a run starts with nothing reached, grasped, lifted, inspected or placed.
        facts=("!ObjectReachedWithArm", "!ObjectGraspedWithGripper", "!ObjectLiftedFromTable",
               "!ObjectInspectedWhileLiftedFromTable", "!ObjectPlacedOnTable"),
    ))


@hookimpl
def btuf_register_scenes(register):
    for name, description, facts in (
        ("pick_place", "The thesis's pick-and-place task: arm tucked under the table, a cube on it.",
         ("ArmBlockedByTable", "ObstacleRemoved")),
        ("pick_place_obstacle", "pick_place with a box between robot and cube that blocks the plain reach.",
         ("ArmBlockedByTable", "!ObstacleRemoved")),
    ):
        register(Scene(name=name, path=os.path.join(_HERE, "scenes", f"{name}.toml"),
                       simulator="pybullet", description=description, facts=facts))
