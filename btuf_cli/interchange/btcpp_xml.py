"""A btuf tree as BehaviorTree.CPP 4 XML (``btuf export TREE -o FILE.xml``).

One ``<BehaviorTree>`` for the tree, one more for each attached branch (called through a
``<SubTree>``); control nodes by their semantics (``mapping``); actions and conditions as
compact tags named after the skill, their parameters as ports; a ``<TreeNodesModel>``
declaring every action, condition and custom decorator with its ports, so that Groot2
shows no unknown node. btuf's own fields travel in ``_btuf_*`` attributes, which BT.CPP
ignores (attributes that do not start with a letter are not ports), so an export
re-imports to the same tree. What BT.CPP will do differently is returned as notes.
"""

from __future__ import annotations

import json
from btuf_cli.errors import BtufError
from btuf_cli.document.model import Node, Tree
from btuf_cli.interchange import mapping
from btuf_cli.interchange.btcpp_builtins import BUILTIN
from btuf_cli.interchange.xmltext import COMMENT, Element, write

#: BT.CPP refuses deeper nesting (its parser's kMaxNestingDepth).
MAX_DEPTH = 256


class Export:
    """The parts of an exported file, which ``to_text`` and the ``.btlog`` writer print: the main
    tree's ID, each <BehaviorTree> by ID (main first), the TreeNodesModel entries of the nodes
    that are not BT.CPP built-ins, <root>'s attributes, and notes on what BT.CPP does differently."""

    def __init__(self, main: str, trees: dict, models: list, root_attrs: list, notes: list):
        self.main, self.trees, self.models, self.root_attrs, self.notes = main, trees, models, root_attrs, notes


def export(tree: Tree, registry=None) -> Export:
    """Build the export of ``tree``; ``registry`` (cached or live) gives the skills' ports."""
    if tree.depth() > MAX_DEPTH:
        raise BtufError(f"the tree is {tree.depth()} levels deep; BehaviorTree.CPP loads at most {MAX_DEPTH}")
    builder = _Builder(tree, registry)
    return builder.run()


def to_text(result: Export) -> str:
    """The tree file: Groot2's layout (declaration, two-space indent, the models last)."""
    root = Element("root", list(result.root_attrs))
    root.children.extend(result.trees.values())
    root.children.append(Element(COMMENT, text="Description of Node Models (used by Groot)"))
    root.children.append(Element("TreeNodesModel", children=list(result.models)))
    return write(root)


def port_text(value) -> str:
    """A parameter as a port's string: booleans as BT.CPP writes them, floats exactly."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def port_value(text: str, type_name: str | None):
    """A port's string as a btuf value of ``type_name`` (int, float, bool, str), or None when it is not one."""
    if type_name == "str":
        return text
    if type_name == "bool":
        return {"true": True, "false": False}.get(text.strip().lower())
    try:
        return int(text) if type_name == "int" else float(text) if type_name == "float" else None
    except ValueError:
        return None


class _Builder:
    def __init__(self, tree: Tree, registry):
        self.tree = tree
        self.registry = registry
        self.notes: list[str] = []
        self.models: dict[str, Element] = {}
        self.trees: dict[str, Element] = {}
        self.leaf_types: dict = {}
        used = {n.name for n in tree.nodes.values() if n.is_leaf} | {n.label for n in tree.nodes.values()
                                                                      if n.role == "placeholder" and n.label}
        self.taken = set(BUILTIN) | set(mapping.CUSTOM_DECORATORS) | used | mapping.RESERVED_IDS

    def run(self) -> Export:
        tree = self.tree
        main = self.tree_id(tree.name, "MainTree")
        self.trees[main] = None  # keeps the main tree first
        self.trees[main] = Element("BehaviorTree", [("ID", main), ("_btuf_name", tree.name),
                                                    ("_btuf_structure", tree.structure),
                                                    ("_btuf_counters", _counters(tree.counters))],
                                   [self.element(tree.root)])
        models = [self.models[k] for k in sorted(self.models)]
        root_attrs = [("BTCPP_format", "4"), ("main_tree_to_execute", main), ("_btuf_format", "1")]
        return Export(main, self.trees, models, root_attrs, self.notes)

    def tree_id(self, wanted: str, fallback: str) -> str:
        """A valid, unused BehaviorTree ID close to ``wanted``."""
        base = "".join("_" if c in mapping.FORBIDDEN else c for c in wanted.strip()) or fallback
        if base[0].isdigit():
            base = "_" + base
        candidate, number = base, 1
        while candidate in self.taken:
            number += 1
            candidate = f"{base}_{number}"
        self.taken.add(candidate)
        return candidate

    # --- nodes -------------------------------------------------------------

    def element(self, node_id: str) -> Element:
        node = self.tree.nodes[node_id]
        if node.role == "attached":
            return self.subtree(node)
        if node.role == "placeholder":
            element = self.placeholder(node)
        elif node.is_leaf:
            element = self.leaf(node)
        elif not node.children:
            element = self.empty(node)
        elif node.kind == "decorator":
            element = self.decorator(node)
        else:
            element = self.control(node)
        element.node = node.id
        if node.role == "reset":
            # The reset still happens, but its success reads as the tree's failure (README: semantics).
            return Element("ForceFailure", [("name", "reset reads as failure")], [element], node=node.id,
                           mirror="reset")
        return element

    def children(self, node: Node) -> list:
        return [self.element(c) for c in node.children]

    def subtree(self, node: Node) -> Element:
        """An attached branch: its own <BehaviorTree>, called by a <SubTree> where it sits."""
        if node.is_leaf or not node.children:
            inner = self.leaf(node) if node.is_leaf else self.empty(node)
        elif node.kind == "decorator":
            inner = self.decorator(node)
        else:
            inner = self.control(node)
        inner.node = node.id
        tree_id = self.tree_id(node.label or node.name, node.id)
        self.trees[tree_id] = Element("BehaviorTree", [("ID", tree_id)], [inner])
        return Element("SubTree", [("ID", tree_id), ("_autoremap", "false")], node=node.id, mirror="same")

    def control(self, node: Node) -> Element:
        attrs = [("name", node.name)]
        if node.kind == "parallel":
            tag = "Parallel"
            policy = node.policy if node.policy is not None else "all"
            attrs += sorted(mapping.parallel_tags(policy, len(node.children)).items())
            if isinstance(policy, int) and policy > len(node.children):
                self.note(f"parallel {node.id} needs {policy} successes of {len(node.children)} children: "
                          "BT.CPP refuses to tick it")
            elif policy != "all" or len(node.children) > 1:
                self.note(f"parallel {node.id}: BT.CPP stops ticking the other children in the tick its count is "
                          "reached; btuf ticks every unfinished child, then decides")
        elif node.kind == "sequence":
            tag = "Sequence" if node.keeps_memory else "ReactiveSequence"
        else:
            tag = "Fallback" if node.keeps_memory else "ReactiveFallback"
        if tag.startswith("Reactive") and sum(self.may_run(c) for c in node.children) > 1:
            self.note(f"{node.kind} {node.id} is reactive: BT.CPP's {tag} throws when a second child "
                      "returns RUNNING")
        return Element(tag, attrs + self.meta(node, {}), self.children(node))

    def decorator(self, node: Node) -> Element:
        name = node.name
        tag = mapping.DECORATOR_TAGS[name]
        ports: dict = {}
        if name in mapping.COUNT_PORTS and "count" in node.params:
            ports[mapping.COUNT_PORTS[name]] = port_text(node.params["count"])
            self.note(f"{name} {node.id}: BT.CPP wakes the tree after each attempt, so tickOnce() makes every "
                      "attempt of a child that finishes at once in one call; btuf makes one a tick")
        elif name == "timeout" and "duration" in node.params:
            ports["msec"] = str(round(float(node.params["duration"]) * 1000))
            self.note(f"timeout {node.id}: BT.CPP's Timeout counts wall-clock milliseconds, btuf's simulated seconds")
        elif name == "one-shot":
            ports["then_skip"] = "false"
            self.note(f"one-shot {node.id}: BT.CPP's RunOnce never runs again; btuf re-arms it between --repeat runs")
        if tag in mapping.CUSTOM_DECORATORS:
            self.model(tag, "Decorator", [], mapping.CUSTOM_DECORATORS[tag])
            self.note(f"decorator {node.id} ({name}) has no BT.CPP counterpart: exported as the custom "
                      f"decorator {tag}, which BT.CPP runs only where it is registered")
        attrs = ([("name", node.label)] if node.label is not None else []) + sorted(ports.items())
        return Element(tag, attrs + self.meta(node, _decorator_params(name, ports)), self.children(node))

    def leaf(self, node: Node) -> Element:
        types = self.leaf_model(node)
        ports = {k: port_text(v) for k, v in sorted(node.params.items())}
        if node.name in BUILTIN:
            self.note(f"{node.kind} {node.id} is named {node.name}, as a BT.CPP built-in node: BT.CPP runs its own")
        attrs = ([("name", node.label)] if node.label is not None else []) + list(ports.items())
        implied = {k: port_value(ports[k], types.get(k)) for k in ports}
        return Element(node.name, attrs + self.meta(node, implied))

    def empty(self, node: Node) -> Element:
        """An empty control node (BT.CPP needs children): the constant it evaluates to in btuf."""
        if node.kind == "decorator":
            raise BtufError(f"decorator {node.id} ({node.name}) has no child; BT.CPP needs one "
                            f"(add one with --in {node.id})")
        fails = (node.kind == "fallback" or node.role == "actions"
                 or (node.kind == "parallel" and node.policy not in (None, "all", "one")))
        attrs = [("name", node.name), ("_btuf_kind", node.kind)]
        return Element("AlwaysFailure" if fails else "AlwaysSuccess", attrs + self.meta(node, {}))

    def placeholder(self, node: Node) -> Element:
        """A BT.CPP node btuf has no counterpart for, as it was imported: its tag and attributes."""
        tag = node.label or node.name
        attrs = [(k, port_text(v)) for k, v in node.params.items()]
        if tag not in BUILTIN:
            what = ("Action" if node.kind == "action" else "Condition" if node.kind == "condition"
                    else "Decorator" if len(node.children) == 1 else "Control")
            self.model(tag, what, [("input", k, None, None, None) for k in node.params
                                   if k[:1].isalpha() and k != "name"])
        return Element(tag, attrs + self.meta(node, {k: port_text(v) for k, v in node.params.items()}),
                       self.children(node))

    def may_run(self, node_id: str) -> bool:
        """Whether a subtree can return RUNNING (conditions never do)."""
        return any(n.kind == "action" for n, _ in self.tree.walk(node_id))

    # --- what travels for btuf -------------------------------------------------

    def meta(self, node: Node, implied_params: dict) -> list:
        """btuf's fields that the tag and ports do not already say, as ``_btuf_*`` attributes."""
        attrs = [("_btuf_id", node.id)]
        if node.role is not None:
            attrs.append(("_btuf_role", node.role))
        if node.label is not None and node.kind in ("sequence", "fallback", "parallel"):
            attrs.append(("_btuf_label", node.label))
        if node.memory is not None:
            attrs.append(("_btuf_memory", "true" if node.memory else "false"))
        if node.policy is not None:
            attrs.append(("_btuf_policy", str(node.policy)))
        for key in ("plugin", "source"):
            if getattr(node, key) is not None:
                attrs.append((f"_btuf_{key}", getattr(node, key)))
        if not _same(node.params, implied_params):
            attrs.append(("_btuf_params", json.dumps(dict(node.params), sort_keys=True, ensure_ascii=False)))
        return attrs

    # --- models ------------------------------------------------------------------

    def leaf_model(self, node: Node) -> dict:
        """Declare the node's skill or condition (once); the btuf types of its ports."""
        key = (node.kind, node.name)
        if key in self.leaf_types:
            return self.leaf_types[key]
        category = "Action" if node.kind == "action" else "Condition"
        entry = self.entry(node)
        if entry is None:
            self.note(f"{node.kind} {node.name} is not installed: its model lists only the ports this tree uses")
            types: dict = {}
            for other in self.tree.nodes.values():  # the first use of a port gives its type
                if (other.kind, other.name) == key:
                    for k, v in other.params.items():
                        types.setdefault(k, _type_of(v))
            ports = [("input", k, mapping.PORT_TYPES[types[k]], None, None) for k in sorted(types)]
            self.model(node.name, category, ports)
        else:
            types = {p["name"]: p["type"] for p in entry.params}
            ports = [("input", p["name"], mapping.PORT_TYPES.get(p["type"], p["type"]),
                      None if p.get("default") is None else port_text(p["default"]), p.get("help") or None)
                     for p in entry.params]
            self.model(node.name, category, ports, entry.description or None)
        self.leaf_types[key] = types
        return types

    def entry(self, node: Node):
        if self.registry is None:
            return None
        kind = "skills" if node.kind == "action" else "conditions"
        found = self.registry.entries[kind].get(node.name, [])
        chosen = [e for e in found if node.plugin is None or e.plugin == node.plugin]
        chosen.sort(key=lambda e: e.plugin == "builtin")  # a plugin's Idler says more than the null world's
        return chosen[0] if chosen else None

    def model(self, name: str, category: str, ports: list, description: str | None = None) -> None:
        if name in self.models:
            return
        element = Element(category, [("ID", name)], [_port(*p) for p in ports])
        if description:
            element.children.append(Element("MetadataFields", children=[Element("Metadata",
                                                                                 [("description", description)])]))
        self.models[name] = element

    def note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)


def _port(direction: str, name: str, type_name=None, default=None, description=None) -> Element:
    attrs = [("name", name)]
    if type_name:
        attrs.append(("type", type_name))
    if default is not None:
        attrs.append(("default", default))
    return Element(f"{direction}_port", attrs, text=description)


def _decorator_params(name: str, ports: dict) -> dict:
    """The params an importer reads back from a decorator's ports."""
    if name in mapping.COUNT_PORTS and mapping.COUNT_PORTS[name] in ports:
        return {"count": port_value(ports[mapping.COUNT_PORTS[name]], "int")}
    if name == "timeout" and "msec" in ports:
        return {"duration": int(ports["msec"]) / 1000}
    return {}


def _type_of(value) -> str:
    return {bool: "bool", int: "int", float: "float"}.get(type(value), "str")


def _same(params, implied: dict) -> bool:
    """Equal values of equal types (3 is not 3.0, nor True 1)."""
    return len(params) == len(implied) and all(
        k in implied and type(implied[k]) is type(v) and implied[k] == v for k, v in params.items())


def _counters(counters) -> str:
    return ",".join(f"{k}={counters[k]}" for k in sorted(counters))
