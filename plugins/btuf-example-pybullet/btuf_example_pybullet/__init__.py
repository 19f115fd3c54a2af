"""btuf-example-pybullet: registers a skill and a condition for btuf's PyBullet world.

btuf imports this module whenever it lists skills, so it imports only ``btuf_cli.api``;
the behaviours are named by ``"module:attribute"`` strings and imported when a run starts.
"""

from btuf_cli.api import Condition, Param, Skill, hookimpl

_B = "btuf_example_pybullet.behaviours:"


@hookimpl
def btuf_register_skills(register):
    register(Skill(
        name="PushObjectSideways",
        description="Slide the object along the table, sideways, with the closed fingers; then retreat.",
        factory=_B + "PushObjectSideways",
        params=(
            Param("dy", float, 0.08, "how far to push the object sideways (m; + is to the robot's left)"),
            Param("speed", float, 1.0, "motion speed scale (1.0 = normal)"),
            Param("timeout", float, 15.0, "give up after this many simulated seconds"),
        ),
        simulators=("pybullet",),
        requires=("!ArmBlockedByTable", "!ObjectGraspedWithGripper", "ObstacleRemoved"),
        achieves=("ObjectPushedSideways",),
        violates=("ObjectPlacedOnTable", "ObjectReachedWithArm"),
    ))


@hookimpl
def btuf_register_conditions(register):
    register(Condition(
        name="ObjectPushedSideways",
        description="A push succeeded and the object rests on the table where it was pushed to.",
        factory=_B + "ObjectPushedSideways",
        simulators=("pybullet",),
    ))
