"""Recording what one action of a tree did during a run, as a demonstration
(``btuf run TREE --record-demo NODE=DEMO``: a programmed teacher).

The simulator offers the samples (optional methods, see ``SimulatorInterface`` in
btuf_cli/api.py): ``demo_bodies()`` when the action starts, and ``demo_sample()`` after
every tick in which it ran, the last one included. Only the action's first run is recorded.
Recording the root (the whole run) also notes the conditions that hold before the first
tick (the header's ``world_facts``): the world the task began in.
"""

from __future__ import annotations

from btuf_cli.errors import BtufError


def parse_option(text: str) -> tuple[str, str]:
    """``NODE=DEMO`` → (node id, file)."""
    node, sep, path = text.partition("=")
    if not sep or not node.strip() or not path.strip():
        raise BtufError(f"--record-demo {text!r}: give NODE=DEMO (a leaf's id and the demonstration file)")
    return node.strip(), path.strip()


def require(sim, node: str) -> None:
    for method in ("demo_sample", "demo_bodies"):
        if not callable(getattr(sim, method, None)):
            raise BtufError(f"--record-demo {node}: the simulator {type(sim).__name__} offers no demonstrations "
                            f"(it has no {method} method)")


class Recorder:
    """An ``on_tick`` hook that samples the world while the behaviour of ``node`` runs."""

    def __init__(self, compiled, node: str, sim):
        require(sim, node)
        found = [b for b, n in compiled.node_of.items() if n == node]
        if not found:
            raise BtufError(f"--record-demo {node}: the tree has no leaf {node!r}")
        self.behaviour = found[0]
        self.sim = sim
        self.samples: list[dict] = []
        self.bodies: dict | None = None
        self.result: str | None = None  # "SUCCESS" or "FAILURE" once the action finished
        self.world_facts = None  # the root's recording: the conditions that held before the first tick
        if node == compiled.tree.root:
            from btuf_cli.learning import timeline

            self.world_facts = timeline.holding(sim)

    def __call__(self, tick, final=False):
        if self.result is not None:
            return
        status = self.behaviour.status.value
        if status == "RUNNING" or (self.samples and status in ("SUCCESS", "FAILURE")):
            if self.bodies is None:
                self.bodies = self.sim.demo_bodies()
            self.samples.append(self.sim.demo_sample())
            if status != "RUNNING":
                self.result = status
        if final and self.samples and self.result is None:
            self.result = "STOPPED"

    def report(self) -> dict:
        from btuf_cli.learning import timeline

        return {"samples": self.samples, "bodies": self.bodies or {}, "result": self.result,
                "conditions": timeline.measured(self.sim), "world_facts": self.world_facts}
