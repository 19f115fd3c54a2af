"""Replaying a btuf trace in both engines: btuf's (py_trees) and BehaviorTree.CPP's (behaviortreepy).

Every leaf returns, whenever it is ticked, the status the trace says it had at the end of
that tick. If the export keeps btuf's semantics, both engines then tick the same leaves in
the same order and reach the same root result; and btuf's own replay writes the trace again,
line for line, which shows the replay is faithful.
"""

from __future__ import annotations

from dataclasses import dataclass

import py_trees
from py_trees.common import Status

from btuf_cli.running import compile as compiler
from btuf_cli.running import engine
from btuf_cli.interchange import btcpp_check, btcpp_xml, btlog
from btuf_cli.plugins.registry import Entry


class Script:
    """Statuses from trace lines (one run): what each node had at the end of each tick."""

    def __init__(self, lines: list[dict]):
        self.by_node: dict = {}
        for line in lines:
            self.by_node.setdefault(line["node"], []).append(line)

    def status(self, node: str, tick: int) -> str:
        last = None
        for line in self.by_node.get(node, ()):
            if line["tick"] > tick:
                break
            last = line
        if last is None:
            return "FAILURE"  # btuf had not ticked it yet: any answer shows up as a difference
        return last["old"] if last["new"] == "INVALID" else last["new"]


class Clock:
    """A world for btuf's engine that only counts ticks."""

    tick_period = 1.0 / 30.0

    def __init__(self):
        self.steps = 0
        self.time = 0.0

    def step(self):
        self.steps += 1
        self.time = self.steps * self.tick_period


class _Leaf(py_trees.behaviour.Behaviour):
    def __init__(self, node: str, script, clock: Clock, ticks: list):
        super().__init__(node)
        self.node, self.script, self.clock, self.ticks = node, script, clock, ticks

    def update(self):
        tick = self.clock.steps + 1
        self.ticks.append((tick, self.node))
        return Status[self.script(self.node, tick)]


@dataclass
class Replayed:
    result: str
    leaf_ticks: list  # (tick, node id), in order
    trace: list  # btuf only: the trace lines the replay wrote


def btuf_replay(tree, script, max_ticks: int) -> Replayed:
    """Run ``tree`` in btuf's engine with leaves answering ``script(node, tick)``."""
    clock = Clock()
    ticks: list = []
    plan = compiler.Plan(tree, "replay")
    for node, _ in tree.walk():
        if node.is_leaf:
            factory = (lambda sim, node_id=node.id: _Leaf(node_id, script, clock, ticks))
            entry = Entry(kind="skills", name=node.name, plugin="replay", factory=None)
            entry.record = type("Record", (), {"factory": staticmethod(factory)})()
            plan.leaves[node.id] = compiler.LeafPlan(node, entry, {})
    compiled = compiler.build(plan, clock)
    tracker = engine.Tracker()
    result = engine.run(compiled, clock, max_ticks=max_ticks, tracker=tracker)
    return Replayed(result.result, ticks, list(tracker.lines(compiled)))


def btcpp_replay(tree, script, max_ticks: int, registry=None, tick: str = "exactly_once") -> Replayed:
    """Export ``tree``, load it with BT.CPP (every leaf registered from the file's own
    TreeNodesModel) and tick it with leaves answering ``script(node, tick)``: with
    ``tickExactlyOnce()`` (one btuf tick), or ``tickOnce()`` (``tick="once"``), which ticks
    again at once when a node wakes the tree."""
    import behaviortreepy as bt

    export = btcpp_xml.export(tree, registry)
    text = btcpp_xml.to_text(export)
    node_of = {uid: node for node, uid in btlog.numbered(export).uid_of.items()}
    ticks: list = []
    clock = [0]

    def leaf(bt_node):
        node = node_of[bt_node.uid()]
        ticks.append((clock[0], node))
        return getattr(bt.NodeStatus, script(node, clock[0]))

    declared = btcpp_check.models(text)
    factory = btcpp_check.factory(declared, action=leaf, condition=leaf)
    loaded = factory.create_tree_from_text(btcpp_check.loadable(text, declared))
    status = bt.NodeStatus.RUNNING
    while status == bt.NodeStatus.RUNNING and clock[0] < max_ticks:
        clock[0] += 1
        status = loaded.tick_exactly_once() if tick == "exactly_once" else loaded.tick_once()
    result = status.name if status != bt.NodeStatus.RUNNING else "FAILURE"
    loaded.halt_tree()
    return Replayed(result, ticks, [])


def runs(lines: list[dict]) -> list[list[dict]]:
    """A trace's lines per run (``--repeat``) or episode, in order."""
    groups: dict = {}
    for line in lines:
        groups.setdefault((line.get("episode"), line.get("run")), []).append(line)
    return list(groups.values())
