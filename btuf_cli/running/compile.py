"""Compiling a tree document into a py_trees tree (the thesis's Algorithm 5).

Two steps, so that bad input is reported before a simulator starts:

* :func:`plan` checks every leaf against the installed plugins (skill or condition
  known, works with the simulator, parameters typed) and every decorator; it needs no
  simulator and raises :class:`~btuf_cli.errors.BtufError` (exit 2).
* :func:`build` calls the plugins' factories with the live simulator and assembles
  the py_trees behaviours; it returns a :class:`Compiled` tree that keeps the map
  behaviour → node id used by traces, live views and reports.

Semantics (see the README, "Running a tree"):

* sequence / fallback: py_trees Sequence / Selector with ``memory=node.keeps_memory``;
* an *empty* action list (role ``actions``) fails: a goal cannot be reached by doing
  nothing (an empty free sequence keeps py_trees' SUCCESS);
* parallel: ``all`` → SuccessOnAll (synchronised), ``one`` → SuccessOnOne, an integer
  M → :class:`ThresholdParallel` (succeeds when ≥ M children succeeded, fails when
  more than N − M failed);
* decorators as in py_trees, except ``timeout`` (:class:`SimTimeout`), which counts
  *simulated* seconds, and ``one-shot``, which fires once per run;
* the reset Idler (role ``reset``) is wrapped in SuccessIsFailure, so a tree whose
  behaviour failed reports FAILURE although the reset succeeded;
* every leaf is guarded: an exception in ``initialise``/``update``/``terminate``, an
  ``update`` that returns no status, or a condition's RUNNING makes the leaf FAILURE with the
  problem as its feedback message, listed in the run's ``errors``.

py_trees is imported here, at module level: this module is only imported by ``run``.
"""

from __future__ import annotations

import importlib
import traceback
from dataclasses import dataclass, field
from typing import Any

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from btuf_cli.errors import INTERNAL, BtufError, SimulatorError
from btuf_cli.document.model import Node, Tree

SUCCESS, FAILURE, RUNNING, INVALID = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.INVALID
_LEAF_KIND = {"action": "skills", "condition": "conditions"}
_LEAF_WHAT = {"action": "skill", "condition": "condition"}


# --- control nodes py_trees lacks ------------------------------------------


class ThresholdParallel(py_trees.composites.Composite):
    """Parallel that succeeds when at least ``threshold`` children succeeded and fails as
    soon as that can no longer happen (more than N − M children failed; thesis Table 2.1).

    Children that finished (SUCCESS or FAILURE) are not ticked again until the parallel
    itself starts afresh; running children are stopped when it finishes.
    """

    def __init__(self, name: str, threshold: int, children=None):
        super().__init__(name, children)
        self.threshold = threshold

    def tick(self):
        if self.status != RUNNING:
            for child in self.children:
                if child.status != INVALID:
                    child.stop(INVALID)
            self.current_child = None
            self.initialise()
        for child in self.children:
            if child.status == SUCCESS or child.status == FAILURE:
                continue
            yield from child.tick()
        successes = sum(1 for c in self.children if c.status == SUCCESS)
        failures = sum(1 for c in self.children if c.status == FAILURE)
        new_status = RUNNING
        if successes >= self.threshold:
            new_status = SUCCESS
            self.feedback_message = f"{successes} of {len(self.children)} succeeded (needs {self.threshold})"
        elif len(self.children) - failures < self.threshold:
            new_status = FAILURE
            self.feedback_message = (
                f"{failures} of {len(self.children)} failed; {self.threshold} successes are no longer possible"
            )
        if new_status != RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

    def stop(self, new_status: Status = INVALID) -> None:
        for child in self.children:
            if child.status == RUNNING:
                child.stop(INVALID)
        py_trees.composites.Composite.stop(self, new_status)


class SimTimeout(py_trees.decorators.Decorator):
    """Fail (and stop the child) when the child is still RUNNING after ``duration``
    *simulated* seconds (py_trees' Timeout counts wall time, which is wrong here)."""

    def __init__(self, name: str, child: Behaviour, sim, duration: float):
        super().__init__(name=name, child=child)
        self.sim, self.duration, self.started = sim, float(duration), 0.0

    def initialise(self) -> None:
        self.started = self.sim.time
        self.feedback_message = ""

    def update(self) -> Status:
        status = self.decorated.status
        if status == RUNNING and self.sim.time - self.started >= self.duration - 1e-9:
            self.feedback_message = f"timed out after {self.duration:g} s (simulated)"
            self.decorated.stop(INVALID)
            return FAILURE
        return status


class NoActions(Behaviour):
    """Stands in for an empty action list: nothing can achieve the goal, so it fails."""

    def update(self) -> Status:
        self.feedback_message = "no actions to achieve the goal"
        return FAILURE


# --- guarding leaves ---------------------------------------------------------


def _describe_exception(exc: BaseException) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _guard(behaviour: Behaviour, errors: list, condition: bool = False) -> None:
    """Make a leaf's plugin bugs a FAILURE of that leaf, listed in ``errors``: an exception
    in its callbacks, an ``update`` that returns something that is not a status, and a
    condition (``condition=True``) that answers RUNNING (conditions decide in one tick).

    For leaves that keep py_trees' own ``tick`` (nearly all), the instance gets an
    equivalent generator with the guard built in, so guarding costs nothing per tick.
    A SimulatorError is not the skill's fault: it propagates and ends the run (exit 3).
    """

    def record(message: str, where: str) -> Status:
        behaviour.feedback_message = message
        if not any(b is behaviour and m == message for b, m, _ in errors):  # once, not every tick
            errors.append((behaviour, message, where))
        return FAILURE

    def failed(exc: Exception) -> Status:
        return record(_describe_exception(exc), traceback.format_exc())

    def wrong(status) -> Status:
        if status is RUNNING:
            message = "returned RUNNING, but a condition must return SUCCESS or FAILURE in one tick (a plugin bug)"
        else:
            message = f"returned {status!r}, not a py_trees status (a plugin bug)"
        return record(message, _returned_from(behaviour, status))

    if type(behaviour).terminate is not Behaviour.terminate:
        terminate = behaviour.terminate

        def guarded_terminate(new_status):
            try:
                terminate(new_status)
            except SimulatorError:
                raise
            except Exception as exc:  # noqa: BLE001 - a broken skill must not take the run down
                failed(exc)

        behaviour.terminate = guarded_terminate

    if type(behaviour).tick is Behaviour.tick:
        b = behaviour

        def tick():
            try:
                if b.status != RUNNING:
                    b.initialise()
                new_status = b.update()
                if type(new_status) is not Status or (condition and new_status is RUNNING):
                    new_status = wrong(new_status)
            except SimulatorError:
                raise
            except Exception as exc:  # noqa: BLE001
                new_status = failed(exc)
            if new_status != RUNNING:
                b.stop(new_status)
            b.status = new_status
            yield b

        behaviour.tick = tick
        behaviour.iterator = tick()
        return

    # A leaf with its own tick(): guard the callbacks instead.
    initialise, update = behaviour.initialise, behaviour.update
    state = {"error": None}

    def guarded_initialise():
        state["error"] = None
        try:
            initialise()
        except SimulatorError:
            raise
        except Exception as exc:  # noqa: BLE001
            state["error"] = exc
            failed(exc)

    def guarded_update():
        if state["error"] is not None:
            return FAILURE
        try:
            new_status = update()
        except SimulatorError:
            raise
        except Exception as exc:  # noqa: BLE001
            return failed(exc)
        if type(new_status) is not Status or (condition and new_status is RUNNING):
            return wrong(new_status)
        return new_status

    behaviour.initialise, behaviour.update = guarded_initialise, guarded_update


def _returned_from(behaviour: Behaviour, status) -> str:
    """Where a wrong status came from, for ``--debug`` (there is no traceback to show)."""
    import inspect

    cls = type(behaviour)
    where = ""
    try:
        lines, first = inspect.getsourcelines(cls.update)
        where = f'  File "{inspect.getsourcefile(cls.update)}", line {first}, in {cls.__qualname__}.update\n'
    except (OSError, TypeError):
        pass
    return f"{where}{cls.__module__}.{cls.__qualname__}.update() returned {status!r}\n"


# --- planning: everything that can be checked without a simulator -----------


@dataclass
class LeafPlan:
    node: Node
    entry: Any  # plugins.Entry
    params: dict


@dataclass
class Plan:
    tree: Tree
    simulator: str
    leaves: dict[str, LeafPlan] = field(default_factory=dict)


#: The deepest tree a run takes: py_trees ticks, stops and iterates trees recursively,
#: a few Python frames a level, so far deeper trees would exhaust the interpreter's stack.
MAX_RUN_DEPTH = 200


def plan(tree: Tree, registry, simulator: str) -> Plan:
    """Check every leaf and decorator of ``tree`` against ``registry`` for ``simulator``."""
    result = Plan(tree, simulator)
    depth = tree.depth()
    if depth > MAX_RUN_DEPTH:
        raise BtufError(
            f"the tree is {depth} levels deep; btuf runs trees of at most {MAX_RUN_DEPTH} levels "
            "(py_trees ticks a tree recursively)"
        )
    for node, _ in tree.walk():
        if node.role == "placeholder":
            raise BtufError(f"node {node.id} is a placeholder for BehaviorTree.CPP's {node.label}, which btuf "
                            f"cannot run (imported with --allow-unknown); replace it (`btuf remove TREE {node.id}`)")
        if node.is_leaf:
            kind = _LEAF_KIND[node.kind]
            what = _LEAF_WHAT[node.kind]
            missing = registry.missing(node.plugin, f"{node.id} {node.display_name}", node.name)
            if missing is not None:
                raise BtufError(missing)
            if node.name not in registry.entries[kind]:
                known_elsewhere = node.name in registry.entries["conditions" if kind == "skills" else "skills"]
                if known_elsewhere:
                    other = "condition" if kind == "skills" else "skill"
                    raise BtufError(f"node {node.id} uses {what} {node.name!r}, but that is a {other}")
                raise BtufError(
                    f"node {node.id} uses {what} {node.name!r}, which no installed plugin provides "
                    "(was it uninstalled? see `btuf skills`)"
                )
            try:
                entry = registry.find(kind, node.name, node.plugin, simulator)
                params = registry.check_params(entry, dict(node.params))
            except BtufError as exc:
                raise BtufError(f"node {node.id}: {exc}") from None
            result.leaves[node.id] = LeafPlan(node, entry, params)
        elif node.kind == "decorator":
            if not node.children:
                raise BtufError(f"decorator {node.id} ({node.name}) has no child; add one with --in {node.id}")
            for option in ("count", "duration"):
                if option in node.params:
                    value = node.params[option]
                    if isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0:
                        raise BtufError(f"decorator {node.id}: {option} must be a positive number")
    return result


def resolve_factory(factory, what: str):
    """A callable, or a lazy ``"module:attr"`` reference, as a callable."""
    if callable(factory):
        return factory
    module_name, _, attr = str(factory).partition(":")
    try:
        obj = importlib.import_module(module_name)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except Exception as exc:  # noqa: BLE001
        raise BtufError(f"{what}: cannot load {factory!r}: {_describe_exception(exc)}", INTERNAL,
                        traceback.format_exc()) from None
    return obj


# --- building -----------------------------------------------------------------


@dataclass
class Compiled:
    """A py_trees tree compiled from a document, with the bookkeeping a run needs."""

    tree: Tree
    root: Behaviour
    node_of: dict  # behaviour → node id (wrappers that are no node are absent)
    behaviour_of: dict  # node id → behaviour
    plan: Plan
    actions: set  # behaviours of action leaves
    conditions: set  # behaviours of condition leaves
    top: list  # the root's children to judge the run by (the reset excluded), in order
    one_shots: list
    errors: list  # (behaviour, message, traceback) of leaves that raised
    placeholders: set  # NoActions stand-ins (their node is the empty action list)

    def node_id(self, behaviour: Behaviour) -> str | None:
        """The node a behaviour stands for; wrappers map to the node they wrap."""
        b = behaviour
        while b is not None:
            found = self.node_of.get(b)
            if found is not None:
                return found
            children = getattr(b, "children", None)
            b = children[0] if children and len(children) == 1 and not isinstance(b, py_trees.composites.Composite) else None
        return None


_DECORATORS = {
    "inverter": py_trees.decorators.Inverter,
    "success-is-failure": py_trees.decorators.SuccessIsFailure,
    "failure-is-success": py_trees.decorators.FailureIsSuccess,
    "success-is-running": py_trees.decorators.SuccessIsRunning,
    "failure-is-running": py_trees.decorators.FailureIsRunning,
    "running-is-success": py_trees.decorators.RunningIsSuccess,
    "running-is-failure": py_trees.decorators.RunningIsFailure,
}


def build(the_plan: Plan, sim) -> Compiled:
    """Call the factories with ``sim`` and assemble the behaviours (after ``sim.reset``)."""
    tree = the_plan.tree
    node_of: dict = {}
    behaviour_of: dict = {}
    actions: set = set()
    conditions: set = set()
    one_shots: list = []
    errors: list = []
    placeholders: set = set()
    factories: dict = {}

    def leaf(node: Node) -> Behaviour:
        lp = the_plan.leaves[node.id]
        key = id(lp.entry)
        what = f"{_LEAF_WHAT[node.kind]} {node.name!r} of plugin {lp.entry.plugin!r}"  # messages name the plugin
        if key not in factories:
            factories[key] = resolve_factory(lp.entry.record.factory if lp.entry.record else lp.entry.factory,
                                             f"node {node.id} ({what})")
        try:
            behaviour = factories[key](sim, **lp.params)
        except BtufError as exc:
            raise BtufError(f"node {node.id} ({what}): {exc}", exc.code, exc.details) from None
        except Exception as exc:  # noqa: BLE001
            raise BtufError(
                f"node {node.id}: {what} could not be built: {_describe_exception(exc)}", INTERNAL,
                traceback.format_exc(),
            ) from None
        if not isinstance(behaviour, Behaviour):
            raise BtufError(
                f"node {node.id}: the factory of {what} returned {type(behaviour).__name__}, "
                "not a py_trees Behaviour (a plugin bug)",
                INTERNAL,
            )
        _guard(behaviour, errors, node.kind == "condition")
        (actions if node.kind == "action" else conditions).add(behaviour)
        return behaviour

    def make(node_id: str) -> Behaviour:
        node = tree.nodes[node_id]
        title = f"{node.id} {node.display_name if node.is_leaf else (node.label or node.name)}"
        if node.is_leaf:
            behaviour = leaf(node)
        elif node.kind == "sequence" and not node.children and node.role == "actions":
            behaviour = NoActions(title)
            placeholders.add(behaviour)
        elif node.kind == "sequence":
            behaviour = py_trees.composites.Sequence(title, memory=node.keeps_memory, children=[make(c) for c in node.children])
        elif node.kind == "fallback":
            behaviour = py_trees.composites.Selector(title, memory=node.keeps_memory, children=[make(c) for c in node.children])
        elif node.kind == "parallel":
            children = [make(c) for c in node.children]
            policy = node.policy if node.policy is not None else "all"
            if policy == "all":
                behaviour = py_trees.composites.Parallel(
                    title, policy=py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=True), children=children
                )
            elif policy == "one":
                behaviour = py_trees.composites.Parallel(
                    title, policy=py_trees.common.ParallelPolicy.SuccessOnOne(), children=children
                )
            else:
                behaviour = ThresholdParallel(title, int(policy), children)
        else:  # decorator
            child = make(node.children[0])
            name = node.name
            if name in _DECORATORS:
                behaviour = _DECORATORS[name](name=title, child=child)
            elif name == "repeat":
                behaviour = py_trees.decorators.Repeat(title, child, int(node.params["count"]))
            elif name == "retry":
                behaviour = py_trees.decorators.Retry(title, child, int(node.params["count"]))
            elif name == "timeout":
                behaviour = SimTimeout(title, child, sim, float(node.params["duration"]))
            elif name == "one-shot":
                behaviour = py_trees.decorators.OneShot(title, child, py_trees.common.OneShotPolicy.ON_COMPLETION)
                one_shots.append(behaviour)
            else:  # validate() keeps this unreachable
                raise BtufError(f"decorator {node.id}: unknown decorator {name!r}")
        node_of[behaviour] = node.id
        behaviour_of[node.id] = behaviour
        if node.role == "reset":
            # The reset still happens, but its success must not read as the tree's success.
            wrapper = py_trees.decorators.SuccessIsFailure(name=f"{node.id} reset (reads as failure)", child=behaviour)
            return wrapper
        return behaviour

    root = make(tree.root)
    root_node = tree.nodes[tree.root]
    top = [
        behaviour_of[c] for c in root_node.children if tree.nodes[c].role != "reset"
    ] if root_node.kind == "fallback" else []
    compiled = Compiled(tree, root, node_of, behaviour_of, the_plan, actions, conditions, top, one_shots, errors, placeholders)
    for behaviour in root.iterate():
        try:
            behaviour.setup()
        except BtufError:
            raise
        except Exception as exc:  # noqa: BLE001
            where = compiled.node_id(behaviour) or behaviour.name
            raise BtufError(f"node {where}: setup failed: {_describe_exception(exc)}", INTERNAL,
                            traceback.format_exc()) from None
    return compiled


def reset(compiled: Compiled) -> None:
    """Bring the tree back to its start (between --repeat runs): stop everything, re-arm one-shots."""
    compiled.root.stop(INVALID)
    for behaviour in compiled.one_shots:
        behaviour.final_status = None
    compiled.errors.clear()
