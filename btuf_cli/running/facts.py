"""Facts as the world has them now: a fact is a condition's name (``!`` negates it), and
it holds when that condition, ticked once against the live world, succeeds.

Used wherever btuf asks the world rather than the tree: the facts a failed action
required (suggest.py), and what a skill that succeeded promised (promises.py).
"""

from __future__ import annotations


def split(fact: str) -> tuple[str, bool]:
    """``"!ArmBlockedByTable"`` → ("ArmBlockedByTable", True)."""
    return (fact[1:], True) if fact.startswith("!") else (fact, False)


def has_condition(registry, simulator: str, name: str) -> bool:
    """Whether an installed condition of that name works with ``simulator``."""
    return any(e.works_with(simulator) for e in registry.entries["conditions"].get(name, []))


def tick_once(behaviour) -> tuple[bool | None, str]:
    """Tick a condition once: (True, message) when it succeeds, (False, …) when it fails,
    (None, …) when it ran or raised (a check must never break a run)."""
    from py_trees.common import Status

    try:
        behaviour.tick_once()
        status = behaviour.status.value
        message = behaviour.feedback_message or ""
        if status == "RUNNING":
            behaviour.stop(Status.INVALID)
            return None, message or "it was still running after one tick"
        behaviour.stop(behaviour.status)  # let it release what it holds
    except Exception as exc:  # noqa: BLE001
        return None, f"{type(exc).__name__}: {exc}"
    return status == "SUCCESS", message


class World:
    """Conditions built once against a live simulator, by name, and ticked on demand."""

    def __init__(self, registry, simulator: str, sim):
        self.registry, self.simulator, self.sim = registry, simulator, sim
        self._built: dict = {}  # condition name → behaviour, or None when it cannot be built

    def condition(self, name: str):
        if name not in self._built:
            from btuf_cli.running.compile import resolve_factory

            try:
                entry = self.registry.find("conditions", name, None, self.simulator)
                factory = resolve_factory(entry.record.factory if entry.record else entry.factory, name)
                self._built[name] = factory(self.sim)
            except Exception:  # noqa: BLE001 - an unknown or broken condition is an unknown fact
                self._built[name] = None
        return self._built[name]

    def check(self, name: str) -> tuple[bool | None, str]:
        """Whether condition ``name`` holds now (None: unknown), and its message."""
        behaviour = self.condition(name)
        if behaviour is None:
            return None, f"no condition {name}? can be built for {self.simulator!r}"
        return tick_once(behaviour)
