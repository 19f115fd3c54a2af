"""btuf-example: the hook implementations btuf finds through the entry point.

This module is imported whenever btuf lists skills, so it imports nothing heavy:
the behaviours live in ``btuf_example.behaviours`` and are named by a
``"module:attribute"`` string, imported only when a run starts.
"""

from btuf_cli.api import Condition, Param, Skill, hookimpl

_B = "btuf_example.behaviours:"


@hookimpl
def btuf_register_skills(register):
    register(
        Skill(
            name="Knock",
            description="Knock on the door, one knock a tick; afterwards Knocked holds.",
            factory=_B + "Knock",
            params=(Param("times", int, 2, "how many knocks (one tick each)"),),
            simulators=("null",),
            achieves=("Knocked",),
        )
    )


@hookimpl
def btuf_register_conditions(register):
    register(
        Condition(
            name="Knocked",
            description="Whether someone has knocked on the door.",
            factory=_B + "Knocked",
            simulators=("null",),
        )
    )
