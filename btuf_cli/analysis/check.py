"""`btuf check`: a tree's mistakes found from the facts its skills declare, before any run.

Ögren's design criteria for backward-chained trees (thesis 3.2.4) as a static check:
every action's required facts are established before it runs, no action undoes a
sub-goal that a later one still needs, every goal can be reached, nothing is dead.
The analysis is the thesis's AND-OR view of the tree: the facts that hold are pushed
through it in tick order (a sequence is AND, a fallback OR), with three values per
fact - holds, does not hold, or left to the world (not known at the start). The
README ("Checking a tree") states the exact rules and their limits.

Pure functions on the Tree model and the registry's plain declarations: nothing here
imports py_trees, a simulator or the command line, so a check costs milliseconds.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field, replace

from btuf_cli.running import facts, suggest
from btuf_cli.errors import BtufError
from btuf_cli.analysis.factflow import (EMPTY, FAILS, HOLDS, WORLD, Analysis, Value, Leaf, ONE, START, truth, declared_facts,
                       declared_leaf, literal, start_facts)
from btuf_cli.analysis.fixes import Fixes
from btuf_cli.document.model import Node, Tree

#: Every rule: id → (severity, what it finds). Ids are what --ignore and check.ignore take.
RULES = {
    "precondition": ("error", "an action's required fact is not established on every path that reaches it"),
    "violated-subgoal": ("error", "an action undoes a fact that held before it and that a later action needs"),
    "assumption": ("note", "an action relies on a fact the world decides at the start: nothing achieves or checks it"),
    "branch-cannot-succeed": ("error", "a chained branch whose actions cannot succeed where it stands"),
    "always-holds": ("warning", "a condition that always holds where it is checked, so what it guards never runs "
                                "(a note for a chained branch's guard: redundant here, robust elsewhere)"),
    "never-runs": ("warning", "a part of the tree that can never run"),
    "cannot-succeed": ("error", "by the declarations the tree can never succeed"),
    "goal-unachieved": ("warning", "a goal condition that its action list does not achieve"),
    "no-goal": ("warning", "an action list without a goal condition: every run redoes all of it"),
    "reactive-retry": ("warning", "a fallback without memory with an action before another child"),
    "reactive-restart": ("warning", "a sequence without memory with two children that run actions"),
    "self-preempt": ("warning", "a reactive check above an action that the action's own side effects flip"),
    "parallel-threshold": ("error", "a parallel whose success threshold exceeds its children"),
    "decorator-empty": ("error", "a decorator without a child"),
    "empty-actions": ("error", "an empty action list: nothing can achieve its goal"),
    "unknown-leaf": ("error", "a skill or condition that no installed plugin provides"),
    "wrong-simulator": ("error", "a skill or condition that does not work with the simulator"),
    "ambiguous": ("error", "a name that several plugins register"),
    "bad-param": ("error", "a parameter the skill does not declare, of the wrong type, or outside its range or choices"),
    "unknown-fact": ("warning", "a declared fact that names no known condition"),
    "ignore-list": ("warning", "an ignore entry that names no rule or no node of the tree"),
}
#: Rules of `btuf plugins --check` (the plugins' own declarations).
PLUGIN_RULES = {
    "unknown-fact": ("error", "a declared fact that names no known condition"),
    "untyped-param": ("error", "a parameter whose default does not fit its type (the type was left out)"),
    "param-default": ("error", "a parameter whose default is outside its own choices or range"),
    "no-idler": ("error", "a simulator without an Idler skill (the guided structure needs one)"),
    "fact-conflict": ("warning", "a skill that both achieves and violates a fact"),
    "unknown-simulator": ("warning", "a skill, condition or scene for a simulator that is not installed"),
    "broken-plugin": ("error", "a plugin that could not be loaded"),
}
SEVERITIES = ("error", "warning", "note")


@dataclass(frozen=True)
class Finding:
    """One finding: what is wrong at a node, why, and the commands that fix it (best first)."""

    severity: str
    rule: str
    node: str | None
    message: str
    why: str = ""
    fixes: tuple[str, ...] = ()
    related: tuple[str, ...] = ()  # other nodes it names (the action that fails, for violated-subgoal)
    needs: tuple = field(default=(), compare=False, repr=False)  # (node, fact, want) the fixes establish

    def line(self) -> str:
        text = f"{self.severity} {self.node or '-'} [{self.rule}] {self.message}"
        if self.why:
            text += f": {self.why}"
        if self.fixes:
            text += f"; fix: {self.fixes[0]}"
        return text

    def as_json(self, subject: str = "node") -> dict:
        return {"severity": self.severity, "rule": self.rule, subject: self.node, "message": self.message,
                "why": self.why, "fix": self.fixes[0] if self.fixes else None, "fixes": list(self.fixes),
                "related": list(self.related)}


@dataclass
class Report:
    findings: list[Finding] = field(default_factory=list)
    ignored: int = 0
    reached: frozenset = frozenset()  # the nodes some path of the ideal flow reaches

    def count(self, severity: str) -> int:
        return sum(f.severity == severity for f in self.findings)


# --- from the registry --------------------------------------------------------------


def _lookup(registry, kind: str, name: str, plugin: str | None, simulator: str):
    """(the registry entry a leaf's name means or None, its problem as (rule, message, why) or None)."""
    what = kind[:-1]
    found = registry.entries[kind].get(name, [])
    if not found:
        if registry.entries["conditions" if kind == "skills" else "skills"].get(name):
            why = f"{name} is a {'condition' if kind == 'skills' else 'skill'}"
        else:
            why = registry._unknown(kind, what, name) + " (was it uninstalled?)"
        return None, ("unknown-leaf", f"no installed plugin provides the {what} {name!r}", why)
    if plugin is not None:
        found = [e for e in found if e.plugin == plugin]
        if not found:
            return None, ("unknown-leaf", f"plugin {plugin!r} provides no {what} {name!r}", "")
    usable = [e for e in found if e.works_with(simulator)]
    if not usable:  # what it declares is about another world
        sims = ", ".join(sorted({s for e in found for s in e.simulators}))
        return None, ("wrong-simulator", f"{what} {name!r} does not work with simulator {simulator!r}", f"only with {sims}")
    try:
        return registry.find(kind, name, plugin, simulator), None
    except BtufError as exc:
        return usable[0], ("ambiguous", str(exc), "")


def _leaves(tree: Tree, registry, simulator: str, findings: list, target: str = "TREE") -> dict:
    """Every leaf with what its registry entry declares; problems with names and parameters become findings."""
    leaves, looked_up = {}, {}
    for node in tree.nodes.values():
        if not node.is_leaf:
            continue
        kind = "skills" if node.kind == "action" else "conditions"
        key = (kind, node.name, node.plugin)
        if key not in looked_up:
            looked_up[key] = _lookup(registry, kind, node.name, node.plugin, simulator)
        entry, problem = looked_up[key]
        missing = registry.missing(node.plugin, f"{node.id} {node.display_name}", node.name) if problem is not None else None
        if missing is not None:
            problem = ("unknown-leaf", missing, "")
        if problem is not None:
            findings.append(_finding(problem[0], node.id, problem[1], problem[2]))
        if entry is not None and problem is None and node.params:
            try:
                registry.check_params(entry, dict(node.params))
            except BtufError as exc:
                findings.append(_finding("bad-param", node.id, str(exc), fixes=_param_fixes(registry, entry, node, target)))
        if node.kind == "condition":
            leaf = Leaf(node, entry, fact=facts.canonical(registry, facts.write(node.name, dict(node.params))))
        else:
            leaf = declared_leaf(registry, node, entry)
        leaves[node.id] = leaf
    return leaves


# --- the check -------------------------------------------------------------------------


def check(tree: Tree, registry, simulator: str, scene: str | None = None, target: str = "TREE",
          ignore: tuple = ()) -> Report:
    """Every finding for ``tree`` against the installed declarations, in tick order, with
    the tree's own ``check.ignore`` and ``ignore`` left out (counted in ``Report.ignored``)."""
    findings: list[Finding] = []
    walked = list(tree.walk())  # tick order, walked once
    leaves = _leaves(tree, registry, simulator, findings, target)
    known, closed = start_facts(registry, simulator, scene)
    tracked = declared_facts(registry, [leaf.fact for leaf in leaves.values() if leaf.fact])
    start = {fact: Value(ONE[truth], START) for fact, truth in known.items()}
    default = Value(ONE[FAILS if closed else WORLD], START)
    analysis = Analysis(tree, leaves, start, default, tracked, walked)
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 4 * max(depth for _, depth in walked) + 200))
    try:
        analysis.run(tree.root, ({}, None))
    finally:
        sys.setrecursionlimit(limit)
    context = _Context(tree, registry, simulator, target, analysis, leaves, [node for node, _ in walked], scene)
    findings += _structure(context)
    findings += _facts(context)
    findings += _goals(context)
    findings += _dead(context, findings)
    findings += _ignore_list(tree, ignore)
    findings = [_recovered(context, f) for f in findings]
    ignore = tuple(tree.ignore) + tuple(ignore)
    report = _silenced(context.order, findings, ignore)
    report.reached = frozenset(n for n, flow in analysis.inputs.items() if flow[0] is not None)
    if not report.count("error"):  # what is left says nothing of why the tree cannot succeed
        extra = _silenced(context.order, _cannot_succeed(context), ignore)
        report.findings += extra.findings
        report.ignored += extra.ignored
    return report


@dataclass
class _Context:
    tree: Tree
    registry: object
    simulator: str
    target: str
    analysis: Analysis
    leaves: dict
    nodes: list  # in tick order
    scene: str | None = None

    def __post_init__(self):
        import shlex

        self.quoted = shlex.quote(self.target)  # the tree as fix commands name it
        self.parents = self.tree.parents()
        self.order = {node.id: index for index, node in enumerate(self.nodes)}
        self.fixes = Fixes(self.tree, self.target, self.registry, self.simulator, self.analysis, self.leaves,
                           self.nodes, self.order)

    def ideal_in(self, node_id):
        return self.analysis.inputs.get(node_id, EMPTY)[0]

    def ideal_out(self, node_id):
        out = self.analysis.outputs.get(node_id)
        return (None, None) if out is None else (out[0][0], out[1][0])

    def node(self, node_id) -> Node:
        return self.tree.nodes[node_id]

    def label(self, node_id: str) -> str:
        node = self.tree.nodes[node_id]
        return f"{node_id} {node.shown_name if node.is_leaf else (node.label or node.name)}"

    def has_condition(self, fact: str) -> bool:
        return facts.has_condition(self.registry, self.simulator, fact)

    def establish(self, node: Node, fact: str, want: bool, check_first: bool, whole: bool = False) -> tuple[str, ...]:
        """Commands that establish ``fact`` before ``node``: backward chaining (check it first,
        act only when it fails) when ``check_first``, else the achieving action before it;
        a later achiever in the same list is moved instead, when it can run there. With
        ``whole``, only those after which the rest of the list succeeds too."""
        where = suggest._where(self.tree, node.id)
        if where is None:
            return ()
        rest = list(self.node(where[0]).children[where[1]:]) if whole else None
        return self.add(self.ideal_in(node.id), fact, want, *where, check_first, exclude=node.name, before=node.id,
                        rest=rest)

    def add(self, state, fact: str, want: bool, parent: str, index: int | None, check_first: bool,
            exclude: str | None = None, before: str | None = None, rest=None) -> tuple[str, ...]:
        """Commands that make ``fact`` hold at ``index`` of list ``parent`` (None: its end)."""
        return self.fixes.commands(state, fact, want, parent, index, check_first, exclude, before, rest)


def _show(fact: str, want: bool) -> str:
    return fact if want else f"not {fact}"


def _param_fixes(registry, entry, node: Node, target: str) -> tuple[str, ...]:
    """``btuf set … --unset KEY`` for each parameter that does not fit its declaration:
    back to the skill's default, in place."""
    import shlex

    bad = []
    for key in sorted(node.params):
        try:
            registry.check_params(entry, {key: node.params[key]})
        except BtufError:
            bad.append(key)
    return tuple(f"btuf set {shlex.quote(target)} {node.id} --unset {key}" for key in bad)


def _finding(rule: str, node: str | None, message: str, why: str = "", fixes=(), related=(), severity=None,
             needs=()):
    return Finding(severity or RULES[rule][0], rule, node, message, why, tuple(fixes), tuple(related), needs)


def _structure(ctx: _Context) -> list[Finding]:
    """Rules on the tree's shape and reactivity (no facts needed)."""
    out = []
    tree = ctx.tree
    acting = set(tree.nodes) - ctx.analysis.action_free
    for node in ctx.nodes:
        if node.kind == "parallel" and isinstance(node.policy, int) and node.policy > len(node.children):
            out.append(_finding("parallel-threshold", node.id, f"parallel {node.id} needs {node.policy} successes "
                                f"but has {len(node.children)} children", "it can never succeed"))
        if node.kind == "decorator" and not node.children:
            out.append(_finding("decorator-empty", node.id, f"decorator {node.id} ({node.name}) has no child",
                                "`btuf run` refuses it", (f"btuf add-action {ctx.quoted} SKILL --in {node.id}",)))
        if node.kind == "sequence" and node.role == "actions" and not node.children:
            out.append(_empty_actions(ctx, node))
        if node.kind in ("sequence", "fallback") and not node.keeps_memory:
            busy = [c for c in node.children if c in acting]
            if len(busy) >= 2 and node.kind == "fallback":
                out.append(_finding(
                    "reactive-retry", node.id,
                    f"fallback {node.id} has no memory and {ctx.label(busy[0])} comes before {ctx.label(busy[1])}",
                    f"it re-tries {busy[0]} every tick while {busy[1]} runs, and pre-empts it as soon as {busy[0]} "
                    "runs again; give the fallback memory",
                    (f"btuf set {ctx.quoted} {node.id} --memory",), related=busy[:2]))
            elif len(busy) >= 2 and (pair := _restarting(ctx, busy)):
                earlier, later = pair
                guard = _guard(ctx, earlier)
                why = (f"it re-ticks {earlier} from the start every tick, so while {later} runs {earlier} starts "
                       "again and pre-empts it: two running children") if guard is None else (
                       f"it re-checks {guard}? in {earlier} every tick, and {later} makes it stop holding, so "
                       f"{earlier}'s actions start again and pre-empt {later}")
                fixes = (*(_guarding(ctx, earlier, later) if guard is None else ()),
                         f"btuf set {ctx.quoted} {node.id} --memory")
                out.append(_finding(
                    "reactive-restart", node.id,
                    f"sequence {node.id} has no memory and two children that run actions, {earlier} and {later}",
                    why, fixes, related=(earlier, later)))
        if node.kind == "action":
            out += _self_preempt(ctx, node)
    return out


def _guard(ctx: _Context, node_id: str) -> str | None:
    """The condition that guards a chained branch (a fallback whose first child is a
    condition: Ögren's postcondition-precondition-action), or None."""
    node = ctx.node(node_id)
    if node.kind != "fallback" or not node.children:
        return None
    first = ctx.node(node.children[0])
    return first.name if first.kind == "condition" else None


def _guarding(ctx: _Context, node_id: str, later: str) -> tuple[str, ...]:
    """The ``chain --replace`` edits that guard an action with a condition it declares it
    achieves (postcondition-precondition-action) and ``later`` does not undo: re-ticked
    while that holds, the branch runs nothing, and the list stays reactive, which memory
    would not."""
    leaf = ctx.leaves.get(node_id)
    node = ctx.node(node_id)
    if node.kind != "action" or leaf is None:
        return ()
    undone = _undone(ctx, later)
    skill = ctx.registry.typed("skills", leaf.entry) if leaf.entry is not None else node.name  # the same plugin's
    return tuple(f"btuf chain {ctx.quoted} --replace {node_id} --condition {fact} --action {skill}"
                 for fact, want in leaf.achieves if want and fact not in undone and not facts.parse(fact)[1])


def _undone(ctx: _Context, node_id: str) -> set:
    """The facts that an action in the subtree of ``node_id`` may make stop holding."""
    facts = set()
    for node_id in ctx.tree.subtree_ids(node_id):
        leaf = ctx.leaves.get(node_id)
        if ctx.node(node_id).kind == "action" and leaf is not None:
            facts |= {fact for fact, want in leaf.violates if want}
    return facts


def _restarting(ctx: _Context, busy: list[str]) -> tuple[str, str] | None:
    """The first pair of acting children of a sequence without memory where re-ticking the
    earlier one starts its actions again while the later one runs. A chained branch does
    not: while its condition holds it succeeds at once and runs nothing, so it acts again
    only when the world undoes its condition (the reactivity backward chaining wants) or
    when a later child's actions do (a restart the skills' facts show)."""
    for i, earlier in enumerate(busy[:-1]):
        guard = _guard(ctx, earlier)
        for later in busy[i + 1:]:
            if guard is None or guard in _undone(ctx, later):
                return earlier, later
    return None


def _empty_actions(ctx: _Context, node: Node) -> Finding:
    goal = ctx.parents.get(node.id)
    wanted = [c for c in ctx.node(goal).children if ctx.node(c).kind == "condition"] if goal else []
    words = "" if (ctx.tree.guided and node.id == "S1") else f" --in {node.id}"
    fixes = [fix for c in wanted for fix in ctx.add(ctx.ideal_in(node.id), ctx.leaves[c].fact, True, node.id, None,
                                                    check_first=False)]
    return _finding("empty-actions", node.id, f"the action list {node.id} is empty",
                    "nothing can achieve its goal, so it fails whenever it runs",
                    fixes or (f"btuf add-action {ctx.quoted} SKILL{words}",))


def _self_preempt(ctx: _Context, node: Node) -> list[Finding]:
    leaf = ctx.leaves.get(node.id)
    if leaf is None or leaf.entry is None:
        return []
    out = []
    flips = {(fact, not want) for fact, want in leaf.violates}  # side effects, possibly mid-motion
    child, parent = node.id, ctx.parents.get(node.id)
    while parent is not None:
        above = ctx.node(parent)
        if above.kind in ("sequence", "fallback") and not above.keeps_memory:
            for earlier in above.children[: above.children.index(child)]:
                check = ctx.node(earlier)
                if check.kind != "condition":
                    continue
                # A sequence's check pre-empts when it fails, a fallback's when it holds.
                ends = (check.name, above.kind == "fallback")
                if ends in flips:
                    state = "hold" if ends[1] else "stop holding"
                    out.append(_finding(
                        "self-preempt", node.id,
                        f"{node.shown_name} makes {check.name} {state} as a side effect, and {ctx.label(earlier)} above it "
                        f"in {above.kind} {above.id} is re-checked every tick",
                        f"{node.shown_name} can pre-empt itself mid-motion; keep the check out of the reactive part "
                        f"(memory) or check it before", related=(earlier,)))
        child, parent = parent, ctx.parents.get(parent)
    return out


def _facts(ctx: _Context) -> list[Finding]:
    """Preconditions, violated sub-goals, assumptions, unknown facts, branches that cannot succeed."""
    out: list[Finding] = []
    violated: dict = {}  # (violator, fact, want) → victims
    reported_facts: set = set()
    for node in ctx.nodes:
        leaf = ctx.leaves.get(node.id)
        if node.kind != "action" or leaf is None or leaf.entry is None:
            continue
        for text in (*leaf.entry.requires, *leaf.entry.achieves, *leaf.entry.violates):
            fact = literal(text)[0]
            problem = _unknown_fact(ctx.registry, fact)
            if problem and (node.name, fact) not in reported_facts:
                reported_facts.add((node.name, fact))
                out.append(_finding("unknown-fact", node.id, f"{node.shown_name} declares the fact {fact!r}, "
                                    f"which {problem[0]}", problem[1] + "the check cannot see it"))
        flow = ctx.analysis.inputs.get(node.id)
        if flow is None:
            continue
        ideal, recovery = flow
        for fact, want in leaf.requires:
            if ideal is not None:
                value = ctx.analysis.value(ideal, fact)
                wrong = truth(not want)
                if wrong in value.vals:
                    breakers = sorted({v for v, left in value.broke if left == wrong})
                    if breakers:
                        for violator in breakers:
                            violated.setdefault((violator, fact, want), []).append(node.id)
                        continue
                    out.append(_precondition(ctx, node, fact, want, value))
                elif WORLD in value.vals:
                    fixes = ctx.establish(node, fact, want, check_first=True)
                    out.append(_finding("assumption", node.id, f"{node.shown_name} needs {_show(fact, want)}, which nothing "
                                        "before it achieves or checks",
                                        "it relies on the world to start that way", fixes))
            elif recovery is not None:
                value = ctx.analysis.value(recovery, fact)
                if truth(not want) in value.vals:
                    out.append(_finding(
                        "precondition", node.id, f"{node.shown_name} needs {_show(fact, want)}, which is not established "
                        "when it runs", "it runs only after an earlier action failed, and then that may not hold",
                        ctx.establish(node, fact, want, check_first=True), severity="warning"))
    for (violator, fact, want), victims in violated.items():
        first = ctx.node(victims[0])
        names = ", ".join(ctx.label(v) for v in dict.fromkeys(victims))
        out.append(_finding(
            "violated-subgoal", violator, f"{ctx.node(violator).name} undoes {_show(fact, want)}, which held before it",
            f"{names} still needs it later", ctx.establish(first, fact, want, check_first=False),
            related=tuple(dict.fromkeys(victims)), needs=(first.id, fact, want)))
    return _branches(ctx, out)


def _unknown_fact(registry, fact: str) -> tuple[str, str] | None:
    """(what is wrong, a hint) when a declared fact names no known condition, or gives that
    condition a parameter it does not declare; None when the fact is fine."""
    conditions = registry.entries["conditions"]
    name = facts.condition_of(fact)
    if name not in conditions:
        return "names no known condition", _close(name, conditions)
    unknown = facts.unknown_parameters(registry, fact)
    if unknown:
        declared = sorted({p["name"] for e in conditions[name] for p in e.params})
        return (f"gives {name} the parameter {unknown[0]!r} it does not declare",
                f"its parameters: {', '.join(declared) or 'none'}; ")
    return None


def _close(name: str, known) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(known), n=2, cutoff=0.6)
    return f"did you mean {' or '.join(close)}? " if close else ""


def _precondition(ctx: _Context, node: Node, fact: str, want: bool, value: Value) -> Finding:
    definite = value.vals == ONE[truth(not want)]
    reasons = []
    for source in sorted(value.by, key=lambda s: ctx.order.get(s, -1)):
        if source == "":
            reasons.append("the run starts without it" if want else "it holds when the run starts")
        elif ctx.node(source).kind == "condition":
            reasons.append(f"it runs only when {ctx.label(source)} {'fails' if want else 'holds'}")
        else:
            reasons.append(f"{ctx.label(source)} leaves it {'false' if want else 'true'}")
    if definite and "" in value.by and len(value.by) == 1:
        reasons.append("nothing before it achieves it")
    what = f"{node.shown_name} needs {_show(fact, want)}, which " + (
        "does not hold here" if definite else "does not hold on every path that reaches it")
    return _finding("precondition", node.id, what, " and ".join(reasons),
                    ctx.establish(node, fact, want, check_first=not definite), needs=(node.id, fact, want))


def _branches(ctx: _Context, out: list[Finding]) -> list[Finding]:
    """A chained branch whose action list can never succeed: one finding for the branch in place
    of its actions' precondition errors; removing it is the fix when later actions achieve its
    condition anyway (the thesis's subtask 2). Inner branches first, so each says its own."""
    for node in reversed(ctx.nodes):
        if node.role != "chained" or not node.children:
            continue
        actions = node.children[-1]
        success, failure = ctx.ideal_out(actions)
        if ctx.ideal_in(actions) is None or success is not None or failure is None:
            continue  # it reaches its goal, or a check above always ends it first
        inside = set(ctx.tree.subtree_ids(actions))
        causes = [f for f in out if f.node in inside and f.severity == "error"
                  and f.rule in ("precondition", "violated-subgoal")]
        inner = [f.node for f in out if f.node in inside and f.rule == "branch-cannot-succeed"]
        checks = [c for c in node.children[:-1] if ctx.node(c).kind == "condition"]
        later = _later_achiever(ctx, node, [ctx.node(c).name for c in checks])
        # What its one cause lacks fixes it, where the rest of its list then succeeds too.
        fixes = ((f"btuf remove {ctx.quoted} {node.id}",) if later else ()) + tuple(
            fix for f in (causes if len(causes) + len(inner) == 1 else ()) if f.needs
            for fix in ctx.establish(ctx.node(f.needs[0]), f.needs[1], f.needs[2], False, whole=True))
        why = "; ".join([f"{f.node}: {f.message} ({f.why})" for f in causes] +
                        [f"its branch {b} cannot succeed either" for b in inner]) or "its actions never succeed here"
        if later:
            why += f"; {ctx.label(later[0])} achieves {later[1]} later anyway"
        for cause in causes:
            out.remove(cause)
        out.append(_finding("branch-cannot-succeed", node.id,
                            f"the actions of chained branch {node.id} ({node.name}?) cannot succeed where it stands",
                            why, fixes))
    return out


#: Errors that say an action (or a branch's actions) never succeed where it stands.
_FAILING = {"precondition": lambda f, ctx: [f.node], "violated-subgoal": lambda f, ctx: list(f.related),
            "branch-cannot-succeed": lambda f, ctx: [ctx.node(f.node).children[-1]]}


def _recovered(ctx: _Context, finding: Finding) -> Finding:
    """An error whose failure a fallback above recovers from - a later child there (an
    attached alternative, say) can still succeed - is a warning: the tree may succeed."""
    if finding.severity != "error" or finding.rule not in _FAILING:
        return finding
    for failing in _FAILING[finding.rule](finding, ctx):
        child, parent = failing, ctx.parents.get(failing)
        while parent is not None:
            above = ctx.node(parent)
            if above.kind == "fallback":
                later = above.children[above.children.index(child) + 1:]
                rescue = next((c for c in later if ctx.node(c).role != "reset" and ctx.ideal_out(c)[0] is not None), None)
                if rescue is not None:
                    why = f"{finding.why}; when it fails, {ctx.label(rescue)} runs instead and can succeed"
                    return replace(finding, severity="warning", why=why.lstrip("; "))
            child, parent = parent, ctx.parents.get(parent)
    return finding


def _later_achiever(ctx: _Context, node: Node, facts: list[str]) -> tuple[str, str] | None:
    """(a later action in the same list, the fact) when one achieves one of ``facts``."""
    parent = ctx.parents.get(node.id)
    if parent is None:
        return None
    siblings = ctx.node(parent).children
    for sibling in siblings[siblings.index(node.id) + 1:]:
        for inner, _ in ctx.tree.walk(sibling):
            leaf = ctx.leaves.get(inner.id)
            if inner.kind == "action" and leaf is not None:
                for fact, want in leaf.achieves:
                    if want and fact in facts:
                        return inner.id, fact
    return None


def _goal_parts(ctx: _Context, node: Node):
    """A goal-like fallback (the guided F0 and its copies, a chained branch): (checks, action list)."""
    if node.kind != "fallback" or node.role not in ("goal", "chained") or not node.children:
        return None
    actions = ctx.node(node.children[-1])
    if actions.role != "actions":
        return None
    return [c for c in node.children[:-1] if ctx.node(c).kind == "condition"], actions


def _goals(ctx: _Context) -> list[Finding]:
    out = []
    for node in ctx.nodes:
        parts = _goal_parts(ctx, node)
        if parts is None:
            continue
        checks, actions = parts
        if not actions.children:
            continue  # empty-actions says it
        start, (after, _) = ctx.ideal_in(actions.id), ctx.ideal_out(actions.id)
        if not checks and len(node.children) == 1:
            out.append(_no_goal(ctx, node, actions, start, after))
            continue
        if after is None:
            continue
        for check in checks:
            fact = ctx.leaves[check].fact
            if fact not in ctx.analysis.tracked:
                continue
            value = ctx.analysis.value(after, fact)
            if HOLDS in value.vals:
                continue
            fixes = ctx.add(after, fact, True, actions.id, None, check_first=False)
            undoers = sorted({b for b in value.by if b and ctx.node(b).kind == "action"}
                             | {b for b, _ in value.broke}, key=lambda b: ctx.order.get(b, -1))
            why = (f"{', '.join(ctx.label(b) for b in undoers)} undoes it" if undoers else
                   "no action there achieves it")
            out.append(_finding(
                "goal-unachieved", check, f"{ctx.label(check)} is the goal of {node.id}, but it does not hold "
                f"after the actions of {actions.id}", why, fixes))
    return out


def _no_goal(ctx: _Context, node: Node, actions: Node, start, after) -> Finding:
    """Subtask 3: without a goal check nothing tells the tree that the work is done."""
    candidates = []
    if after is not None:
        for fact, value in after.items():
            achieved = value.vals == ONE[HOLDS] and any(b and ctx.node(b).kind == "action" for b in value.by)
            already = start is not None and ctx.analysis.value(start, fact).vals == ONE[HOLDS]
            if achieved and not already and ctx.has_condition(fact):
                latest = max(ctx.order.get(b, -1) for b in value.by)
                candidates.append((-latest, fact))
    words = "" if (ctx.tree.guided and node.id == "F0") else f" --in {node.id}"
    fixes = [f"btuf add-condition {ctx.quoted} {_condition_words(fact)}{words}" for _, fact in sorted(candidates)]
    return _finding("no-goal", node.id, f"{node.id} has no goal condition before its actions {actions.id}",
                    "nothing checks whether their work is done, so every run does all of it again", fixes)


def _condition_words(fact: str) -> str:
    """``Near(margin=0.2)`` → ``Near --param margin=0.2``: the fact as `btuf add-condition` takes it."""
    import shlex

    name, params = facts.parse(fact)
    return " ".join([name, *(f"--param {shlex.quote(f'{k}={facts.value_text(params[k])}')}" for k in sorted(params))])


def _dead(ctx: _Context, findings: list[Finding]) -> list[Finding]:
    """never-runs and always-holds: parts the ideal flow never reaches."""
    out = []
    flagged = {f.node for f in findings if f.severity != "note"}
    ends = {f.node for f in findings if f.rule == "branch-cannot-succeed"}  # findings that say a part is dead
    inputs = ctx.analysis.inputs
    for node in ctx.nodes:
        if node.id not in inputs or not node.children:
            continue
        children = node.children
        for index, child in enumerate(children[:-1]):
            check = ctx.node(child)
            ideal = ctx.ideal_in(child)
            if node.kind == "fallback" and check.kind == "condition" and ideal is not None:
                value = ctx.analysis.value(ideal, ctx.leaves[child].fact)
                if value.vals == ONE[HOLDS]:
                    out.append(_always_holds(ctx, node, check, value))
                    flagged.add(node.id if node.role == "chained" else child)
                    ends.add(node.id if node.role == "chained" else child)
        for index, child in enumerate(children):
            if child in inputs or index == 0:
                continue
            before = children[index - 1]
            if before not in inputs:
                continue  # the run of dead siblings was reported at its first
            if _explained(ctx, node.id, before, flagged, ends):
                continue
            out.append(_finding("never-runs", child, f"{ctx.label(child)} never runs", _dead_because(ctx, node, before)))
    return out


def _explained(ctx: _Context, parent: str, before: str, flagged: set, ends: set) -> bool:
    """Whether a finding in the sibling before, or one above that says the part is dead, says why."""
    if any(n in flagged for n in ctx.tree.subtree_ids(before)):
        return True
    while parent is not None:
        if parent in ends:
            return True
        parent = ctx.parents.get(parent)
    return False


def _dead_because(ctx: _Context, parent: Node, before: str) -> str:
    success, failure = ctx.ideal_out(before)
    if success is None and failure is None:
        return f"{ctx.label(before)} before it never finishes: a reactive check above it ends it first"
    if parent.kind == "fallback":
        return f"{ctx.label(before)} before it always succeeds here"
    if ctx.node(before).kind == "condition":
        return f"{ctx.label(before)} before it never holds here"
    return f"{ctx.label(before)} before it never succeeds here"


def _always_holds(ctx: _Context, parent: Node, check: Node, value: Value) -> Finding:
    actions = [s for s in sorted(value.by, key=lambda s: ctx.order.get(s, -1)) if s and ctx.node(s).kind == "action"]
    checks = [s for s in sorted(value.by, key=lambda s: ctx.order.get(s, -1)) if s and s not in actions]
    if actions:
        why = f"{', '.join(ctx.label(s) for s in actions)} achieved it before"
        robust = f"{' or '.join(ctx.node(s).name for s in actions)} fails to achieve it or the world undoes it"
    elif checks:
        why = f"{', '.join(ctx.label(s) for s in checks)} found it holding before, and nothing undid it since"
        robust = "the world undoes it after that check"
    else:
        why = "the run starts with it" + ("" if ctx.scene is None else f" in scene {ctx.scene}")
        robust = "a run starts without it"
    if parent.role == "chained":
        # A guard is the thesis's robustness (3.2.4): redundant in this world, needed in others.
        return _finding("always-holds", parent.id, f"the condition {check.name}? of chained branch {parent.id} "
                        "always holds where it stands, so its actions never run here",
                        f"{why}; redundant in this {'scene' if ctx.scene else 'world'}, it keeps the tree robust "
                        f"where {robust}", severity="note")
    return _finding("always-holds", check.id, f"{ctx.label(check.id)} always holds here, so the rest of {parent.id} "
                    "never runs", why)


def _cannot_succeed(ctx: _Context) -> list[Finding]:
    root = ctx.tree.root
    if ctx.ideal_in(root) is None or ctx.ideal_out(root)[0] is not None:
        return []
    node_id, trail = root, []
    while True:
        node = ctx.node(node_id)
        if not node.children:
            break
        reached = [c for c in node.children if c in ctx.analysis.inputs and ctx.ideal_in(c) is not None]
        if not reached:
            break
        if node.kind == "sequence":
            failing = [c for c in reached if ctx.ideal_out(c)[0] is None]
            node_id = failing[0] if failing else reached[-1]
        else:
            choices = [c for c in reached if ctx.node(c).role != "reset"]
            node_id = (choices or reached)[0 if node_id == root else -1]
        trail.append(node_id)
    why = f"{ctx.label(node_id)} never succeeds where it stands" if trail else "nothing in it can succeed"
    return [_finding("cannot-succeed", root, "by its skills' declarations this tree can never succeed", why)]


def _ignore_list(tree: Tree, extra: tuple) -> list[Finding]:
    out = []
    for entry in (*tree.ignore, *extra):
        rule, _, node = entry.partition("@")
        if rule not in RULES:
            out.append(_finding("ignore-list", None, f"the ignore entry {entry!r} names no rule of btuf check",
                                _close(rule, RULES) + "see the README's list of rules"))
        elif node and node not in tree.nodes:
            out.append(_finding("ignore-list", None, f"the ignore entry {entry!r} names no node of the tree",
                                "was the node removed?"))
    return out


def _silenced(order: dict, findings: list[Finding], ignore: tuple) -> Report:
    wanted = set(ignore)
    report = Report()
    for finding in findings:
        if finding.rule in wanted or f"{finding.rule}@{finding.node}" in wanted:
            report.ignored += 1
        else:
            report.findings.append(finding)
    report.findings.sort(key=lambda f: (order.get(f.node, len(order)), SEVERITIES.index(f.severity)))
    return report


def parse_ignore(entries) -> tuple[str, ...]:
    """``--ignore`` values: known rule ids, each optionally ``@NODE``; a one-line error otherwise."""
    from btuf_cli.document.model import IGNORE_RE

    for entry in entries or ():
        rule = entry.partition("@")[0]
        if not IGNORE_RE.match(entry) or rule not in RULES:
            hint = _close(rule, RULES).strip() or "the README lists them"
            raise BtufError(f"--ignore {entry!r}: takes a rule of btuf check, optionally @NODE ({hint})")
    return tuple(entries or ())


# --- the plugins' own declarations ----------------------------------------------------


def check_plugins(registry) -> list[Finding]:
    """`btuf plugins --check`: facts naming no condition, parameters without a fitting type or
    with a default outside their range, simulators without an Idler, broken plugins."""
    out = []

    def add(rule, subject, message, why=""):
        out.append(Finding(PLUGIN_RULES[rule][0], rule, subject, message, why))

    simulators = registry.entries["simulators"]
    for info in registry.broken():
        add("broken-plugin", info.name, f"plugin {info.name!r} is broken", info.error)
    for kind in ("skills", "conditions"):
        what = kind[:-1]
        for name in registry.names(kind):
            for entry in registry.entries[kind][name]:
                subject = f"{entry.plugin}:{name}"
                for field_name in ("requires", "achieves", "violates"):
                    for text in getattr(entry, field_name):
                        fact = literal(text)[0]
                        problem = _unknown_fact(registry, fact)
                        if problem:
                            add("unknown-fact", subject, f"{what} {name} {field_name} {fact!r}, which {problem[0]}",
                                problem[1].rstrip() or "facts are condition names, Name(key=value) with parameters")
                both = {literal(t) for t in entry.achieves} & {literal(t) for t in entry.violates}
                for fact, want in sorted(both):
                    add("fact-conflict", subject, f"skill {name} both achieves and violates {_show(fact, want)}")
                for param in entry.params:
                    out += _param_findings(subject, name, param)
                for sim in entry.simulators:
                    if sim not in simulators:
                        add("unknown-simulator", subject, f"{what} {name} is for simulator {sim!r}, which is not "
                            "installed")
    for name in registry.incomplete_simulators():
        add("no-idler", name, f"simulator {name!r} has no Idler skill",
            "the guided structure's I0 and I1 need one (register Skill('Idler', …, simulators=(…,)))")
    for name in registry.names("simulators"):
        for entry in simulators[name]:
            for text in entry.facts:
                if _unknown_fact(registry, literal(text)[0]):
                    add("unknown-fact", f"{entry.plugin}:{name}", f"simulator {name} starts with {text!r}, which "
                        "names no known condition")
    for name in registry.names("scenes"):
        for entry in registry.entries["scenes"][name]:
            if entry.simulator not in simulators:
                add("unknown-simulator", f"{entry.plugin}:{name}", f"scene {name} is for simulator "
                    f"{entry.simulator!r}, which is not installed")
            for text in entry.facts:
                if _unknown_fact(registry, literal(text)[0]):
                    add("unknown-fact", f"{entry.plugin}:{name}", f"scene {name} starts with {text!r}, which names "
                        "no known condition")
    return out


def _param_findings(subject: str, owner: str, param: dict) -> list[Finding]:
    from btuf_cli.document.params import coerce, within

    default, kind = param.get("default"), param["type"]
    if default is None:
        return []
    if kind == "str" and not isinstance(default, str):
        guess = {bool: "bool", int: "int", float: "float"}.get(type(default), "the right type")
        return [Finding("error", "untyped-param", subject, f"parameter {param['name']!r} of {owner} has no type: "
                        f"its default {default!r} is not a string",
                        f"declare it as Param({param['name']!r}, {guess}, {default!r}, …)")]
    try:
        within(coerce(default, kind, param["name"], owner), param, owner)
    except BtufError as exc:
        return [Finding("error", "param-default", subject, f"the default of parameter {param['name']!r} does not fit "
                        "its own declaration", str(exc))]
    return []
