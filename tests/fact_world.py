"""A test plugin for the null world whose skills do exactly what they declare.

A skill fails (on any tick) unless every fact it ``requires`` holds; after ``ticks``
RUNNING ticks it makes its ``achieves`` hold, then its ``violates`` stop holding, and
succeeds. A skill of ``SKIPPING`` (``skips_when_achieved``) succeeds on its first tick,
changing nothing, where its ``achieves`` hold already. Each condition reads its fact. Where declarations are the truth like this,
`btuf check` must be right: tests/test_check_soundness.py holds it to that.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from btuf_cli.api import Condition, Param, Skill, hookimpl

FACTS = ("HasKey", "DoorOpen", "LightOn", "BoxOpen", "ToyFound")

#: name → (requires, achieves, violates)
SKILLS = {
    "FetchKey": ((), ("HasKey",), ()),
    "UnlockDoor": (("HasKey",), ("DoorOpen",), ("HasKey",)),
    "SwitchLightOn": (("DoorOpen",), ("LightOn",), ()),
    "OpenBox": (("LightOn",), ("BoxOpen",), ()),
    "FindToy": (("BoxOpen", "LightOn"), ("ToyFound",), ()),
    "CloseDoor": (("DoorOpen",), ("!DoorOpen",), ("LightOn",)),
    "TidyUp": (("!BoxOpen",), (), ("ToyFound",)),
    "CloseBox": (("BoxOpen",), ("!BoxOpen",), ()),
    "Rest": ((), (), ()),
    "GrabKey": ((), ("HasKey",), ("DoorOpen",)),  # snatches the key and lets the door fall shut
}
#: The skills that do nothing where their achieves hold already.
SKIPPING = ("GrabKey",)


def _holds(facts: dict, literal: str) -> bool:
    return not facts.get(literal[1:], False) if literal.startswith("!") else facts.get(literal, False)


def _make(facts: dict, literal: str, value: bool) -> None:
    if literal.startswith("!"):
        facts[literal[1:]] = not value
    else:
        facts[literal] = value


class FactSkill(py_trees.behaviour.Behaviour):
    def __init__(self, world, name: str, ticks: int = 1):
        super().__init__(name)
        self.world, self.ticks, self.count = world, ticks, 0
        self.requires, self.achieves, self.violates = SKILLS[name]

    def initialise(self):
        self.count = 0

    def update(self):
        missing = [r for r in self.requires if not _holds(self.world.facts, r)]
        if missing:
            self.feedback_message = f"needs {', '.join(missing)}"
            return Status.FAILURE
        if self.name in SKIPPING and all(_holds(self.world.facts, a) for a in self.achieves):
            return Status.SUCCESS
        if self.count < self.ticks:
            self.count += 1
            return Status.RUNNING
        for fact in self.achieves:
            _make(self.world.facts, fact, True)
        for fact in self.violates:
            _make(self.world.facts, fact, False)
        return Status.SUCCESS


class FactCheck(py_trees.behaviour.Behaviour):
    def __init__(self, world, name: str):
        super().__init__(name)
        self.world, self.fact = world, name

    def update(self):
        return Status.SUCCESS if self.world.facts.get(self.fact, False) else Status.FAILURE


def _skill_factory(name):
    return lambda world, ticks=1: FactSkill(world, name, ticks)


def _condition_factory(name):
    return lambda world: FactCheck(world, name)


@hookimpl
def btuf_register_skills(register):
    for name, (requires, achieves, violates) in SKILLS.items():
        register(Skill(name, f"{name}, exactly as declared.", _skill_factory(name),
                       params=(Param("ticks", int, 1, "RUNNING ticks before it succeeds", min=1),),
                       simulators=("null",), requires=requires, achieves=achieves, violates=violates,
                       skips_when_achieved=name in SKIPPING))


@hookimpl
def btuf_register_conditions(register):
    for fact in FACTS:
        register(Condition(fact, f"Whether {fact} holds.", _condition_factory(fact), simulators=("null",)))
