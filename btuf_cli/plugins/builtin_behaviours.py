"""Behaviours of the built-in ``null`` world (imported only when a run starts)."""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from btuf_cli.errors import BtufError


class NullWorld:
    """A simulator with no physics: a clock and a set of named facts.

    Option (``btuf run --simulator null --sim-option tick_period=0.1``): ``tick_period``,
    simulated seconds per tick (default 1/30)."""

    tick_period = 1.0 / 30.0

    def __init__(self, gui: bool = False, **options):
        period = options.pop("tick_period", self.tick_period)
        if options:
            raise BtufError(f"null simulator: unknown option(s) {', '.join(sorted(options))} (it takes tick_period)")
        if isinstance(period, bool) or not isinstance(period, (int, float)) or period <= 0:
            raise BtufError(f"null simulator: tick_period must be a positive number of seconds, not {period!r}")
        self.tick_period = float(period)
        self.time = 0.0
        self.steps = 0
        self.facts: dict[str, bool] = {}

    def reset(self, scene: str | None, seed: int) -> None:
        self.time, self.steps, self.facts = 0.0, 0, {}

    def step(self) -> None:
        self.steps += 1
        self.time = self.steps * self.tick_period

    # World files (btuf run --world, btuf world): the clock and the facts are the whole world.
    changes = ("fact.NAME=true|false",)

    def save(self) -> dict:
        return {"time": self.time, "steps": self.steps, "facts": dict(sorted(self.facts.items())),
                "bodies": {}}

    @staticmethod
    def check_state(state: dict) -> None:
        """Refuse a saved state that ``save`` could not have written, naming the field."""
        unknown = sorted(set(state) - {"time", "steps", "facts", "bodies"})
        if unknown:
            raise BtufError(f"the saved null world has an unknown field {unknown[0]!r}")
        facts, steps, clock = state.get("facts"), state.get("steps"), state.get("time", 0.0)
        if not isinstance(facts, dict) or not all(isinstance(v, bool) for v in facts.values()):
            raise BtufError("the saved null world's facts must be an object of true or false")
        if type(steps) is not int or not 0 <= steps < 2 ** 63:
            raise BtufError("the saved null world's steps must be a count (a whole number, 0 or more)")
        if type(clock) not in (int, float) or not 0 <= clock < float("inf"):  # also refuses nan
            raise BtufError("the saved null world's time must be a finite number of seconds, 0 or more")
        if state.get("bodies", {}) != {}:
            raise BtufError("the saved null world's bodies must be {} (the null world has none)")

    def restore(self, scene: str | None, seed: int, state: dict) -> None:
        self.check_state(state)
        self.reset(scene, seed)
        self.steps, self.facts = state["steps"], dict(state["facts"])
        self.time = self.steps * self.tick_period

    def change(self, setting: str, value: str | None) -> None:
        kind, _, fact = setting.partition(".")
        if kind != "fact" or not fact:
            raise BtufError(f"cannot change {setting!r}; offered: {', '.join(self.changes)}")
        if value not in ("true", "false"):
            raise BtufError(f"{setting} must be set to true or false, like {setting}=true")
        self.facts[fact] = value == "true"

    def close(self) -> None:
        pass


class _Timed(py_trees.behaviour.Behaviour):
    """RUNNING for ``ticks`` ticks after it starts, then ``finish()``'s status."""

    def __init__(self, world: NullWorld, ticks: int = 1):
        super().__init__(type(self).__name__)
        if ticks < 0:
            raise BtufError(f"{type(self).__name__}: ticks must be >= 0")
        self.world, self.ticks, self.count = world, ticks, 0

    def initialise(self) -> None:
        self.count = 0

    def update(self) -> Status:
        if self.count < self.ticks:
            self.count += 1
            return Status.RUNNING
        return self.finish()

    def finish(self) -> Status:
        return Status.SUCCESS


class Idler(_Timed):
    def __init__(self, world: NullWorld):
        super().__init__(world, 0)


class Wait(_Timed):
    def __init__(self, world: NullWorld, ticks: int = 1, result: str = "SUCCESS"):
        super().__init__(world, ticks)
        if result not in ("SUCCESS", "FAILURE"):
            raise BtufError("Wait: result must be SUCCESS or FAILURE")
        self.result = Status.SUCCESS if result == "SUCCESS" else Status.FAILURE

    def finish(self) -> Status:
        if self.result is Status.FAILURE:
            self.feedback_message = "scripted failure"
        return self.result


class SetFact(_Timed):
    def __init__(self, world: NullWorld, fact: str = "done", value: bool = True, ticks: int = 1):
        super().__init__(world, ticks)
        self.fact, self.value = fact, value

    def finish(self) -> Status:
        self.world.facts[self.fact] = self.value
        return Status.SUCCESS


class Raise(py_trees.behaviour.Behaviour):
    def __init__(self, world: NullWorld, message: str = "scripted failure"):
        super().__init__("Raise")
        self.message = message

    def update(self) -> Status:
        raise RuntimeError(self.message)


class FactHolds(py_trees.behaviour.Behaviour):
    def __init__(self, world: NullWorld, fact: str = "done"):
        super().__init__("FactHolds")
        self.world, self.fact = world, fact

    def update(self) -> Status:
        holds = self.world.facts.get(self.fact, False)
        self.feedback_message = f"{self.fact} {'holds' if holds else 'does not hold'}"
        return Status.SUCCESS if holds else Status.FAILURE
