"""The engine: tick a compiled tree at a fixed rate in simulated time (thesis 3.3.11).

One tick is: tick the root once, then ``sim.step()`` (skills set targets and read
state; they never step the world). A run ends when the root returns SUCCESS or
FAILURE, or at ``max_ticks`` / ``timeout`` simulated seconds, when running behaviours
are stopped (``root.stop(INVALID)``) and the run counts as failed with that reason.

Status changes are recorded while the tick generator runs: each behaviour the tick
visits is compared with its last recorded status (one dict lookup), and behaviours
that were RUNNING but were stopped without being visited (pre-empted) are checked
after the tick. Nothing walks the whole tree, so recording costs a few percent of
py_trees' own tick (``bench/bench_engine.py``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import py_trees
from py_trees.common import Status

from btuf_cli.running.compile import Compiled, NoActions
from btuf_cli.errors import INTERNAL, BtufError, SimulatorError

SUCCESS, FAILURE, RUNNING, INVALID = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.INVALID


@dataclass
class Failure:
    """What a failed run blames: the node, why, and what was true at that moment."""

    node: str | None
    reason: str
    kind: str | None = None  # "action", "condition", "goal", "limit", "control", "error"
    tick: int = 0
    facts: dict = field(default_factory=dict)  # fact → holds (evaluated when it failed)
    goal: str | None = None  # for a failed goal: the goal fallback's id
    undone_by: str | None = None  # for an unmet goal: the action that ran after and declares it undoes it


@dataclass
class RunResult:
    result: str  # "SUCCESS" or "FAILURE"
    ticks: int
    sim_time: float
    wall_time: float
    failure: Failure | None = None
    stopped: str | None = None  # "max-ticks", "timeout", "interrupted" when the engine stopped the tree
    errors: list = field(default_factory=list)  # (node id, message, traceback) of leaves that raised
    ticked: set = field(default_factory=set)  # node ids that were ticked at least once

    @property
    def ok(self) -> bool:
        return self.result == "SUCCESS"

    def as_dict(self) -> dict:
        failure = self.failure
        return {
            "result": self.result,
            "ticks": self.ticks,
            "sim_time": round(self.sim_time, 6),
            "wall_time": round(self.wall_time, 6),
            "failed_node": failure.node if failure else None,
            "reason": failure.reason if failure else None,
            "stopped": self.stopped,
            "errors": [{"node": n, "message": m} for n, m, _ in self.errors],
        }


class Tracker:
    """Status changes as ``(tick, time, behaviour, old, new, message)`` tuples."""

    __slots__ = ("last", "running", "changes")

    def __init__(self):
        self.last: dict = {}  # behaviour → its last recorded status
        # behaviours last recorded as RUNNING, in the order they started (a dict, not a set, so
        # that the stops recorded in one tick come in the same order on every run)
        self.running: dict = {}
        self.changes: list = []

    def lines(self, compiled: Compiled, extra: dict | None = None):
        """The trace as JSON-able dicts (behaviours that are no node, i.e. wrappers, left out)."""
        node_of = compiled.node_of
        for tick, now, behaviour, old, new, message in self.changes:
            node = node_of.get(behaviour)
            if node is None:
                continue
            line = {"tick": tick, "time": round(now, 6), "node": node, "old": old.value, "new": new.value,
                    "message": message or ""}
            if extra:
                line.update(extra)
            yield line


def tip(behaviour):
    """The deepest RUNNING behaviour under ``behaviour``."""
    b = behaviour
    while True:
        running = [c for c in getattr(b, "children", ()) if c.status == RUNNING]
        if not running:
            return b
        b = running[0]


def blame(compiled: Compiled, behaviour) -> Failure:
    """Descend from a failed behaviour to the node that made it fail."""
    b = behaviour
    while True:
        children = list(getattr(b, "children", ()))
        if not children:
            break
        failed = [c for c in children if c.status == FAILURE]
        if isinstance(b, py_trees.decorators.Decorator):
            if failed:
                b = failed[0]
                continue
            break  # the decorator turned its child's result into a failure (inverter, timeout, …)
        if not failed:
            break
        if isinstance(b, py_trees.composites.Selector):
            # All alternatives failed: the first one that did work (not a check) says most.
            workers = [c for c in failed if c not in compiled.conditions]
            chosen = workers[0] if workers else failed[0]
            if chosen in compiled.placeholders:
                checks = [c for c in failed if c in compiled.conditions]
                goal = compiled.node_id(b)
                if checks:
                    c = checks[0]
                    node = compiled.tree.nodes[compiled.node_of[c]]
                    note = f" ({c.feedback_message})" if c.feedback_message else ""
                    return Failure(
                        node.id,
                        f"{node.shown_name} does not hold{note} and nothing in {goal} achieves it "
                        f"(its action list {compiled.node_of[chosen]} is empty)",
                        "goal",
                        goal=goal,
                    )
                return Failure(compiled.node_of[chosen], "the tree has no actions (add some with `btuf add-action`)",
                               "goal", goal=goal)
            b = chosen
            continue
        b = failed[-1] if isinstance(b, py_trees.composites.Sequence) else failed[0]
    node_id = compiled.node_id(b)
    node = compiled.tree.nodes.get(node_id) if node_id else None
    message = b.feedback_message or ""
    if node is None:
        return Failure(node_id, message or f"{b.name} failed", "control")
    if node.kind == "condition":
        reason = f"{node.shown_name} does not hold" + (f" ({message})" if message else "")
        return Failure(node.id, reason, "condition")
    if node.kind == "action":
        return Failure(node.id, f"{node.shown_name} failed" + (f": {message}" if message else ""), "action")
    what = node.label or node.name
    return Failure(node.id, f"{node.kind} {what} failed" + (f": {message}" if message else ""), "control")


def _check_sim(action: str, fn):
    try:
        return fn()
    except BtufError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise SimulatorError(f"the simulator failed in {action}: {type(exc).__name__}: {exc}") from exc


def run(
    compiled: Compiled,
    sim,
    *,
    max_ticks: int | None = None,
    timeout: float | None = None,
    tracker: Tracker | None = None,
    on_tick=None,
    on_failure=None,
    on_action_failure=None,
    on_success=None,
    pace: bool = False,
    should_stop=None,
) -> RunResult:
    """Tick ``compiled`` against ``sim`` until the root finishes or a limit is hit.

    ``on_tick(tick, final=False)`` is called after every tick (live views: keep it cheap),
    and once more with ``final=True`` when the run ends, before anything is stopped;
    ``on_failure(failure, behaviour)`` when the run's judged behaviour first fails
    (the world is still as it was then: evaluate facts, take a snapshot);
    ``on_action_failure(node_id)`` the first time an action fails;
    ``on_success(behaviour, tick)`` whenever a behaviour turns SUCCESS, at once, before the
    tree goes on (promise checks: the world is as the behaviour left it);
    ``should_stop()``, asked every 64 ticks, ends the run as interrupted (worker processes).
    """
    tracker = tracker if tracker is not None else Tracker()
    root = compiled.root
    last, running, changes = tracker.last, tracker.running, tracker.changes
    get = last.get
    top = compiled.top
    captured: dict = {}
    actions = compiled.actions
    action_failed = on_action_failure is None
    period = float(getattr(sim, "tick_period", 1.0 / 30.0))
    start_sim = float(sim.time)
    wall_start = time.perf_counter()
    tick = 0
    stopped = None
    status = INVALID
    try:
        while True:
            tick += 1
            now = sim.time
            try:
                for b in root.tick():
                    s = b.status
                    old = get(b, INVALID)
                    if old is not s:
                        last[b] = s
                        changes.append((tick, now, b, old, s, b.feedback_message))
                        if s is RUNNING:
                            running[b] = None
                        elif old is RUNNING:
                            running.pop(b, None)
                        if s is FAILURE:
                            if not action_failed and b in actions:
                                action_failed = True
                                on_action_failure(compiled.node_of.get(b))
                        elif s is SUCCESS and on_success is not None:
                            on_success(b, tick)
            except BtufError:
                raise
            except Exception as exc:  # noqa: BLE001 - a broken control node, not a leaf
                raise BtufError(f"ticking the tree failed: {type(exc).__name__}: {exc}", INTERNAL) from exc
            if running:
                _stopped_unvisited(tick, now, running, last, changes)
            for child in top:
                if child.status is FAILURE and child not in captured:
                    captured[child] = failure = blame(compiled, child)
                    failure.tick = tick
                    if on_failure is not None:
                        on_failure(failure, child)
            status = root.status
            if on_tick is not None:
                on_tick(tick)
            if status is SUCCESS or status is FAILURE:
                break
            _check_sim("step()", sim.step)
            if pace:
                delay = wall_start + tick * period - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            if max_ticks is not None and tick >= max_ticks:
                stopped = "max-ticks"
                break
            if timeout is not None and sim.time - start_sim >= timeout - 1e-9:
                stopped = "timeout"
                break
            if should_stop is not None and not tick & 63 and should_stop():
                stopped = "interrupted"
                break
    except KeyboardInterrupt:
        stopped = "interrupted"
    if on_tick is not None:
        on_tick(tick, True)  # the last picture, before running behaviours are stopped
    failure = None
    if stopped:
        running_tip = tip(root)
        node_id = compiled.node_id(running_tip)
        node = compiled.tree.nodes.get(node_id) if node_id else None
        what = f" while {node.id} {node.display_name} was running" if node is not None and node.is_leaf else ""
        if stopped == "max-ticks":
            reason = f"stopped after {tick} ticks (--max-ticks {max_ticks}){what}"
        elif stopped == "timeout":
            reason = f"stopped after {sim.time - start_sim:g} s simulated (--timeout {timeout:g}){what}"
        else:
            reason = f"interrupted (Ctrl-C) at tick {tick}{what}"
        failure = Failure(node_id if node is not None else None, reason, "limit", tick)
        root.stop(INVALID)
        _stopped_unvisited(tick, sim.time, running, last, changes)
        result = "FAILURE"
    else:
        result = "SUCCESS" if status is SUCCESS else "FAILURE"
        if result == "FAILURE":
            failure = next((captured[c] for c in top if c in captured), None)
            if failure is None:
                failure = blame(compiled, root)
                failure.tick = tick
                if on_failure is not None:
                    on_failure(failure, root)
    wall = time.perf_counter() - wall_start
    ticked = {compiled.node_of[b] for b in last if b in compiled.node_of}
    errors = [(compiled.node_id(b), message, tb) for b, message, tb in compiled.errors]
    if failure is not None and failure.kind in ("action", "condition"):
        broken = next((m for n, m, _ in errors if n == failure.node), None)
        if broken is not None:  # a plugin bug: say so rather than "failed"
            node = compiled.tree.nodes[failure.node]
            verb = "" if broken.startswith("returned ") else "raised "
            failure.kind, failure.reason = "error", f"{node.display_name} {verb}{broken}"
    return RunResult(result, tick, float(sim.time) - start_sim, wall, failure, stopped, errors, ticked)


def _stopped_unvisited(tick, now, running, last, changes) -> None:
    """Record RUNNING behaviours that were stopped this tick without being visited."""
    done = [b for b in running if b.status is not RUNNING]
    for b in done:
        running.pop(b, None)
        last[b] = b.status
        changes.append((tick, now, b, RUNNING, b.status, b.feedback_message))


__all__ = ["Failure", "NoActions", "RunResult", "Tracker", "blame", "run", "tip"]
