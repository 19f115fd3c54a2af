"""A tiny test plugin for the null world: skills that keep, or break, what they declare.

The fact is ``Done`` (the condition ``Done?`` reads the null world's ``facts``):

- ``Do`` makes it hold and declares ``achieves=("Done",)``;
- ``Pretend`` declares the same and returns SUCCESS without doing anything;
- ``Forget`` makes it stop holding and declares ``violates=("Done",)``;
- ``Clear`` makes it stop holding and declares ``achieves=("!Done",)``;
- ``PretendClear`` declares ``achieves=("!Done",)`` and does nothing.

Used in-process (``load_registry(extra=[("null_promises", null_promises)])``) and as an
installed distribution (its source copied by ``btuf_testing.make_dist``). Registering
imports nothing heavy: the behaviours are made by factories that import py_trees.
"""

from btuf_cli.api import Condition, Skill, hookimpl

SIM = ("null",)
_F = "null_promises:"


def _leaf(name, sim, effect=None, check=None):
    import py_trees
    from py_trees.common import Status

    class Leaf(py_trees.behaviour.Behaviour):
        def update(self):
            if check is not None:
                holds = sim.facts.get(check, False)
                self.feedback_message = f"{check} {'holds' if holds else 'does not hold'}"
                return Status.SUCCESS if holds else Status.FAILURE
            if effect is not None:
                sim.facts["Done"] = effect
            return Status.SUCCESS

    return Leaf(name)


def Do(sim):
    return _leaf("Do", sim, effect=True)


def Pretend(sim):
    return _leaf("Pretend", sim)


def Forget(sim):
    return _leaf("Forget", sim, effect=False)


def Clear(sim):
    return _leaf("Clear", sim, effect=False)


def PretendClear(sim):
    return _leaf("PretendClear", sim)


def Done(sim):
    return _leaf("Done", sim, check="Done")


@hookimpl
def btuf_register_skills(register):
    for name, facts in (
        ("Do", {"achieves": ("Done",)}),
        ("Pretend", {"achieves": ("Done",)}),
        ("Forget", {"violates": ("Done",)}),
        ("Clear", {"achieves": ("!Done",)}),
        ("PretendClear", {"achieves": ("!Done",)}),
    ):
        register(Skill(name, f"{name} (a test skill)", _F + name, simulators=SIM, **facts))


@hookimpl
def btuf_register_conditions(register):
    register(Condition("Done", "Whether Done holds in the null world.", _F + "Done", simulators=SIM))
