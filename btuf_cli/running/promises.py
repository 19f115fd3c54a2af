"""Promise checks: a skill that declares ``achieves`` promises those facts when it succeeds.

The engine calls :class:`Promises` the moment an action turns SUCCESS, before the tree
goes on and before the world is stepped again; each fact the skill achieves that an
installed condition can check is ticked once against the world as the skill left it.
A fact that does not hold is a *broken promise*: a plugin bug, or physics that did not
go as the skill believed (a grasp that slipped). Only skills that declare facts cost
anything, and only when they succeed, so the checks stay on by default.
"""

from __future__ import annotations

from btuf_cli.running import facts


class Promises:
    """The promise checks of one compiled tree against one live world."""

    def __init__(self, compiled, registry, simulator: str, sim):
        self.world = facts.World(registry, simulator, sim)
        self.broken: list[dict] = []
        self._seen: set = set()
        self.promised: dict = {}  # behaviour → [(node id, skill, fact, condition, negated)]
        for node_id, leaf in compiled.plan.leaves.items():
            if leaf.node.kind != "action":
                continue
            checks = []
            for fact in leaf.entry.achieves:
                name, negated = facts.split(fact)
                if facts.has_condition(registry, simulator, name):
                    checks.append((node_id, leaf.node.name, fact, name, negated))
            if checks:
                self.promised[compiled.behaviour_of[node_id]] = checks

    def __call__(self, behaviour, tick: int) -> None:
        """An action succeeded at ``tick``: check what it promised (each broken one reported once)."""
        checks = self.promised.get(behaviour)
        if checks is None:
            return
        for node_id, skill, fact, name, negated in checks:
            holds, message = self.world.check(name)
            if holds is None or holds != negated or (node_id, fact) in self._seen:
                continue
            self._seen.add((node_id, fact))
            state = "holds" if negated else "does not hold"
            why = f" ({message})" if message and message != "yes" else ""
            self.broken.append({
                "node": node_id,
                "skill": skill,
                "fact": fact,
                "tick": tick,
                "message": f"{skill} succeeded, but {name}? {state}{why}",
            })
