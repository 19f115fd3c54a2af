"""btuf's built-in plugin: the ``null`` simulator and a few scripted leaves.

It registers exactly as a third-party plugin does. With no physics behind it, it lets
a user dry-run a tree's logic (``btuf run --simulator null``) and lets btuf's own
tests check the engine's semantics; it stays available under ``--no-plugins``.
"""

from btuf_cli.api import Condition, Param, Simulator, Skill, hookimpl

SIM = ("null",)
_B = "btuf_cli.plugins.builtin_behaviours:"


@hookimpl(trylast=True)
def btuf_register_simulators(register):
    # Its world is a dict of facts that every run starts empty: no declared fact holds.
    register(Simulator("null", "No physics: a clock of facts, for dry runs of a tree's logic.", _B + "NullWorld",
                       closed_world=True))


@hookimpl(trylast=True)
def btuf_register_skills(register):
    register(Skill("Idler", "Return to rest (instant in the null world).", _B + "Idler", simulators=SIM))
    register(
        Skill(
            "Wait",
            "Run for some ticks, then end with the given result.",
            _B + "Wait",
            params=(
                Param("ticks", int, 1, "ticks to stay RUNNING", min=0),
                Param("result", str, "SUCCESS", "the result at the end", choices=("SUCCESS", "FAILURE")),
            ),
            simulators=SIM,
        )
    )
    register(
        Skill(
            "SetFact",
            "After some ticks, make a fact hold (or stop holding) in the null world.",
            _B + "SetFact",
            params=(
                Param("fact", str, "done", "the fact's name"),
                Param("value", bool, True, "whether it holds afterwards"),
                Param("ticks", int, 1, "ticks to stay RUNNING first", min=0),
            ),
            simulators=SIM,
        )
    )
    register(
        Skill(
            "Raise",
            "Raise an exception when ticked (to see how a run reports a broken skill).",
            _B + "Raise",
            params=(Param("message", str, "scripted failure", "the exception's message"),),
            simulators=SIM,
        )
    )


@hookimpl(trylast=True)
def btuf_register_conditions(register):
    register(
        Condition(
            "FactHolds",
            "Whether a fact holds in the null world.",
            _B + "FactHolds",
            params=(Param("fact", str, "done", "the fact's name"),),
            simulators=SIM,
        )
    )
