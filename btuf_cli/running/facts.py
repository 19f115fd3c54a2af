"""Facts, and facts as the world has them now: a fact is a condition's name (``!`` negates
it), or ``Name(key=value, …)`` for a condition with parameters, and it holds when that
condition, built with those parameters and ticked once against the live world, succeeds.

One notion everywhere (``btuf plugins --check``, ``btuf check``, suggestions, promise
checks): :func:`canonical` writes a fact one way - parameters sorted, typed as the
condition declares them, those at their default left out - so that a skill's
``achieves=("Near(margin=0.20)",)`` and a leaf ``Near?`` with ``margin = 0.2`` meet.

Used wherever btuf asks the world rather than the tree: the facts a failed action
required (suggest.py), and what a skill that succeeded promised (promises.py).
"""

from __future__ import annotations


def split(fact: str) -> tuple[str, bool]:
    """``"!ArmBlockedByTable"`` → ("ArmBlockedByTable", True)."""
    return (fact[1:], True) if fact.startswith("!") else (fact, False)


def parse(fact: str) -> tuple[str, dict]:
    """``"Near(margin=0.2)"`` → ("Near", {"margin": 0.2}): a fact's condition and its
    parameters (typed as a user writes them); a fact without ``(…)`` has none."""
    from btuf_cli.document.params import parse_value

    name, paren, rest = fact.partition("(")
    if not paren:
        return fact.strip(), {}
    params = {}
    for pair in rest.rstrip().removesuffix(")").split(","):
        key, _, value = pair.partition("=")
        if key.strip():
            params[key.strip()] = parse_value(value.strip())
    return name.strip(), params


def condition_of(fact: str) -> str:
    """``"!Near(margin=0.2)"`` → "Near": the condition a fact is about."""
    return parse(split(fact)[0])[0]


def write(name: str, params: dict) -> str:
    """A fact as text: ``Name`` or ``Name(key=value,…)`` with sorted keys."""
    if not params:
        return name
    return f"{name}({','.join(f'{k}={value_text(params[k])}' for k in sorted(params))})"


def value_text(value) -> str:
    return ("true" if value else "false") if isinstance(value, bool) else str(value)


def canonical(registry, fact: str) -> str:
    """``fact`` written the one way (module docstring): a parameter the condition declares
    is typed as declared and left out at its default; others are kept as written (all of
    them without a ``registry``)."""
    from btuf_cli.document.params import coerce

    name, negated = split(fact)
    condition, params = parse(name)
    if not params:
        return fact
    found = registry.entries["conditions"].get(condition, []) if registry is not None else []
    declared = {p["name"]: p for e in found for p in e.params}
    kept = {}
    for key, value in params.items():
        spec = declared.get(key)
        if spec is not None:
            try:
                value = coerce(value, spec["type"], key, condition)
            except Exception:  # noqa: BLE001 - plugins --check reports it; here it is just kept
                pass
            if value == spec.get("default") and type(value) is type(spec.get("default")):
                continue
        kept[key] = value
    return ("!" if negated else "") + write(condition, kept)


def undoes(entry, fact: str, registry=None) -> bool:
    """Whether a skill declares that it makes ``fact`` stop holding (``violates`` it, or
    ``achieves`` its negation)."""
    fact = canonical(registry, fact)
    return (fact in {canonical(registry, f) for f in entry.violates}
            or f"!{fact}" in {canonical(registry, f) for f in entry.achieves})


def unknown_parameters(registry, fact: str) -> list[str]:
    """The parameters a fact gives that its condition does not declare."""
    condition, params = parse(split(fact)[0])
    declared = {p["name"] for e in registry.entries["conditions"].get(condition, []) for p in e.params}
    return sorted(k for k in params if k not in declared)


def has_condition(registry, simulator: str, name: str) -> bool:
    """Whether an installed condition checks fact ``name`` in ``simulator`` (a fact with
    parameters: the condition it names)."""
    return any(e.works_with(simulator) for e in registry.entries["conditions"].get(parse(name)[0], []))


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
                condition, params = parse(name)
                entry = self.registry.find("conditions", condition, None, self.simulator)
                factory = resolve_factory(entry.record.factory if entry.record else entry.factory, condition)
                self._built[name] = factory(self.sim, **self.registry.check_params(entry, params))
            except Exception:  # noqa: BLE001 - an unknown or broken condition is an unknown fact
                self._built[name] = None
        return self._built[name]

    def check(self, name: str) -> tuple[bool | None, str]:
        """Whether condition ``name`` holds now (None: unknown), and its message."""
        behaviour = self.condition(name)
        if behaviour is None:
            return None, f"no condition {name}? can be built for {self.simulator!r}"
        return tick_once(behaviour)
