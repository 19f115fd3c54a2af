"""A BehaviorTree.CPP 3 or 4 XML file as a btuf tree (``btuf import FILE.xml -o TREE``).

The file and its ``<include>``s are parsed with defusedxml (entity declarations, the stuff
of XML bombs, are refused) after the leniencies of BT.CPP's own parser (tinyxml2) are
made strict XML: a raw ``&`` or ``<`` inside an attribute, and comments with ``--`` in them.
``<SubTree>``s are inlined. Nodes map by their semantics (``mapping``); a file that btuf
exported maps back to the very tree it came from (its ``_btuf_*`` attributes).

What btuf cannot run the same way is collected, never dropped in silence: *problems*
(node types without a btuf counterpart, unknown skills and conditions, ports a skill does
not declare, scripts) make one error unless ``allow_unknown``, when they become
placeholders that ``btuf run`` reports; *losses* (what btuf keeps but runs differently)
are notes.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

from btuf_cli.document import schema
from btuf_cli.document.store import read_input
from btuf_cli.errors import BtufError
from btuf_cli.document.model import FORMAT_VERSION, ID_RE, PREFIX, Node, Tree, validate
from btuf_cli.interchange import mapping
from btuf_cli.interchange.btcpp_builtins import BUILTIN
from btuf_cli.interchange.btcpp_xml import MAX_DEPTH, port_value

#: What strict XML rejects and tinyxml2 accepts, found in one pass: comments (which may hold
#: ``--``), CDATA (left alone), quoted attribute values with a ``<`` or ``&`` in them, and a bare ``&``.
#: A comment or CDATA section that is never closed runs to the end of the text (``\Z``) and is
#: left for the parser to refuse: searching for each one's end again from every later ``<!--``
#: would take time quadratic in the file's size.
_LENIENT = re.compile(
    r"<!--(?P<comment>.*?)(?P<closed>-->|\Z)|<!\[CDATA\[.*?(?:\]\]>|\Z)"
    r"|(?P<eq>=\s*)(?P<value>\"[^\"&<]*[&<][^\"]*\"|'[^'&<]*[&<][^']*')"
    r"|&(?!(?:amp|lt|gt|quot|apos|#[0-9]+|#x[0-9A-Fa-f]+);)",
    re.S,
)
#: The most nodes an import may make, SubTrees inlined, and the most elements one file may
#: hold: a hundred times the largest real tree, while a few kilobytes of SubTrees that each
#: call the next twice would otherwise expand to millions of nodes and gigabytes.
MAX_NODES = 100_000
_BARE_AMP = re.compile(r"&(?!(?:amp|lt|gt|quot|apos|#[0-9]+|#x[0-9A-Fa-f]+);)")
_GUIDED = {"R0": "root", "S0": "behaviour", "F0": "goal", "S1": "actions", "I1": "idle", "I0": "reset"}


def strict(text: str) -> str:
    """``text`` as strict XML, the way tinyxml2 reads it; line numbers are kept."""

    def fix(match: re.Match) -> str:
        if match.group("comment") is not None and match.group("closed"):
            return "\n" * match.group(0).count("\n")  # comments carry nothing a tree needs
        if match.group("value") is not None:
            value = _BARE_AMP.sub("&amp;", match.group("value")[1:-1]).replace("<", "&lt;")
            quote = match.group("value")[0]
            return f"{match.group('eq')}{quote}{value}{quote}"
        if match.group(0) == "&":
            return "&amp;"
        return match.group(0)

    return _LENIENT.sub(fix, text)


class Document:
    """One parsed file: its path, its <root> element, and each element's line number."""

    def __init__(self, path: Path, root, lines: dict):
        self.path, self.root, self.lines = path, root, lines


class Imported:
    """The tree, and the notes on what btuf keeps but runs differently, or leaves out."""

    def __init__(self, tree: Tree, notes: list):
        self.tree, self.notes = tree, notes


def parse(path: Path) -> Document:
    """One file, parsed safely; every problem is a one-line BtufError."""
    from xml.etree.ElementTree import ParseError, TreeBuilder

    from defusedxml import DefusedXmlException
    from defusedxml.ElementTree import DefusedXMLParser

    data = read_input(path, "XML file")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise BtufError(f"{path}: not XML (not UTF-8 text)") from None
    lines: dict = {}

    class Builder(TreeBuilder):
        def start(self, tag, attrs):
            if len(lines) >= MAX_NODES:
                raise BtufError(f"{path}: holds more than {MAX_NODES} elements (btuf's limit)")
            element = super().start(tag, attrs)
            lines[element] = parser.parser.CurrentLineNumber
            return element

    parser = DefusedXMLParser(target=Builder(), forbid_dtd=False, forbid_entities=True, forbid_external=True)
    try:
        parser.feed(strict(text))
        root = parser.close()
    except DefusedXmlException:
        raise BtufError(f"{path}: XML entity declarations are not allowed (they are how XML bombs work)") from None
    except ParseError as exc:
        raise BtufError(f"{path}: not XML: {exc}") from None
    if root.tag != "root":
        raise BtufError(f"{path}: the top element is <{root.tag}>, not <root>: not a BehaviorTree.CPP file")
    return Document(path, root, lines)


def load(path: Path) -> list[Document]:
    """The file and every file it includes (paths relative to the including file), in load order."""
    documents: list[Document] = []
    seen: dict[Path, Path | None] = {}

    def visit(file: Path, by: Path | None, chain: tuple) -> None:
        resolved = file.resolve()
        if resolved in chain:
            raise BtufError(f"{by}: includes {file}, which includes it back (an include cycle)")
        if resolved in seen:
            return
        seen[resolved] = by
        document = parse(file)
        documents.append(document)
        for include in document.root.findall("include"):
            where = f"{file}:{document.lines.get(include, '?')}"
            if include.get("ros_pkg"):
                raise BtufError(f"{where}: <include ros_pkg=…> needs ROS to find the file; btuf cannot follow it")
            target = include.get("path")
            if not target:
                raise BtufError(f"{where}: <include> without a path")
            child = file.parent / target
            if not child.is_file():
                raise BtufError(f"{where}: the included file {target} does not exist (looked for {child})")
            visit(child, file, chain + (resolved,))

    visit(path, None, ())
    return documents


def convert(documents: list[Document], registry, *, tree_id: str | None = None, name: str = "imported",
            allow_unknown: bool = False) -> Imported:
    """The btuf tree of the chosen main tree, SubTrees inlined; BtufError listing every problem."""
    return _Converter(documents, registry, allow_unknown).run(tree_id, name)


class _Converter:
    def __init__(self, documents: list[Document], registry, allow_unknown: bool):
        self.documents = documents
        self.first = documents[0]
        self.registry = registry
        self.allow_unknown = allow_unknown
        self.trees: dict[str, tuple] = {}  # ID → (element, document)
        self.models: dict[str, tuple] = {}  # ID → (category, {port: btuf type or None})
        self.categories: dict[str, str] = {}  # ID → Action or Condition, from explicit tags
        self.problems: dict[str, dict] = {}  # what → name → [places]
        self.notes: list[str] = []
        self.records: list[dict] = []  # the nodes, in tick order (pre-order)
        self.renamed: set = set()
        origin = self.first.root.get("_btuf_format")
        self.from_btuf = origin is not None
        if self.from_btuf and (not origin.isdigit() or int(origin) > FORMAT_VERSION):
            raise BtufError(f"{self.first.path}: written by a newer btuf (format {origin}); "
                            f"this btuf reads format {FORMAT_VERSION} - upgrade btuf-cli")
        for document in documents:
            self.collect(document)

    def collect(self, document: Document) -> None:
        root = document.root
        found = root.findall("BehaviorTree")
        for number, element in enumerate(found):
            where = self.where(document, element)
            tree_id = element.get("ID")
            if not tree_id:
                if len(found) > 1:
                    raise BtufError(f"{where}: a <BehaviorTree> needs an ID when a file holds several")
                tree_id = f"BehaviorTree_{len(self.trees)}"
            if tree_id in self.trees:
                raise BtufError(f"{where}: a second tree with ID {tree_id!r} "
                                f"(the first is in {self.trees[tree_id][1].path})")
            if len(list(element)) != 1:
                raise BtufError(f"{where}: <BehaviorTree ID={tree_id!r}> must have exactly one child, "
                                f"not {len(list(element))}")
            self.trees[tree_id] = (element, document)
        for element in root.iter():
            if element.tag in ("Action", "Condition") and element.get("ID"):
                self.categories.setdefault(element.get("ID"), element.tag)
        models = root.findall("TreeNodesModel")
        if len(models) > 1:
            raise BtufError(f"{self.where(document, models[1])}: a second <TreeNodesModel> (BT.CPP allows one)")
        for model in models:
            for entry in model:
                ports = {p.get("name"): mapping.TYPE_OF_PORT.get(p.get("type") or "") for p in entry
                         if p.tag.endswith("_port") and p.get("name")}
                if entry.get("ID"):
                    self.models.setdefault(entry.get("ID"), (entry.tag, ports))

    def where(self, document: Document, element) -> str:
        return f"{document.path}:{document.lines.get(element, '?')}"

    def place(self, where: str) -> str:
        """A place as problems list it: the line in the imported file, file:line in an included one."""
        path, _, line = where.rpartition(":")
        return line if path == str(self.first.path) else f"{Path(path).name}:{line}"

    # --- the main tree ---------------------------------------------------------

    def main_tree(self, wanted: str | None) -> str:
        if not self.trees:
            raise BtufError(f"{self.first.path}: no <BehaviorTree> in this file")
        ids = ", ".join(self.trees)
        if wanted is not None:
            if wanted not in self.trees:
                raise BtufError(f"{self.first.path}: no tree {wanted!r} (its trees: {ids})")
            return wanted
        named = self.first.root.get("main_tree_to_execute")
        if named:
            if named not in self.trees:
                raise BtufError(f"{self.first.path}: main_tree_to_execute names {named!r}, which is not a tree "
                                f"of this file (its trees: {ids})")
            return named
        if len(self.trees) == 1:
            return next(iter(self.trees))
        called = {sub.get("ID") for element, _ in self.trees.values() for sub in element.iter()
                  if sub.tag in ("SubTree", "SubTreePlus")}
        top = [t for t in self.trees if t not in called]
        if len(top) == 1:
            self.notes.append(f"the main tree is {top[0]} (the one no SubTree calls; choose another with --tree)")
            return top[0]
        raise BtufError(f"{self.first.path}: it holds several trees ({ids}) and names no main_tree_to_execute; "
                        "choose one with --tree ID")

    def run(self, wanted: str | None, name: str) -> Imported:
        main = self.main_tree(wanted)
        element, document = self.trees[main]
        root_record = self.node(list(element)[0], document, 0, (main,))
        self.raise_problems()
        if self.renamed:
            self.notes.append("read as BehaviorTree.CPP 3: " + ", ".join(sorted(self.renamed)))
        tree = self.assemble(root_record, element, name)
        return Imported(validate(tree, str(self.first.path)), self.notes)

    # --- nodes -------------------------------------------------------------------

    def node(self, element, document: Document, depth: int, calls: tuple) -> dict:
        """The record of one element and everything under it (SubTrees inlined)."""
        if depth > MAX_DEPTH:
            raise BtufError(f"{self.where(document, element)}: nested more than {MAX_DEPTH} levels deep "
                            "(BehaviorTree.CPP's limit)")
        tag = element.tag
        hint = None
        if tag in ("Action", "Condition", "Control", "Decorator"):
            hint, tag = tag, element.get("ID") or ""
            if not tag:
                raise BtufError(f"{self.where(document, element)}: <{hint}> without an ID")
        if tag in mapping.V3_NAMES:
            self.renamed.add(f"{tag} as {mapping.V3_NAMES[tag]}")
            tag = mapping.V3_NAMES[tag]
        if tag == "SubTree":
            return self.inline(element, document, depth, calls)
        children = list(element)
        btuf_id = element.get("_btuf_id")
        mine = self.from_btuf and btuf_id is not None
        if (tag == "ForceFailure" and self.from_btuf and not mine and len(children) == 1
                and children[0].get("_btuf_role") == "reset"):
            return self.node(children[0], document, depth, calls)  # the wrapper btuf adds to its reset
        where = self.where(document, element)
        fields = self.fields(tag, hint, element, children, where, mine)
        if fields.get("role") != "placeholder":
            self.check_scripts(element, where)
        record = {"fields": fields, "want": btuf_id if mine else None, "line": where, "children": []}
        self.records.append(record)
        if len(self.records) > MAX_NODES:
            raise BtufError(f"{self.first.path}: its tree {calls[0]} expands to more than {MAX_NODES} nodes, "
                            "SubTrees inlined (btuf's limit)")
        record["children"] = [self.node(c, document, depth + 1, calls) for c in children]
        return record

    def inline(self, element, document: Document, depth: int, calls: tuple) -> dict:
        target = element.get("ID")
        where = self.where(document, element)
        if not target:
            raise BtufError(f"{where}: <SubTree> without an ID")
        if target not in self.trees:
            raise BtufError(f"{where}: SubTree {target!r} is not a tree of this file or its includes "
                            f"(its trees: {', '.join(self.trees)})")
        if target in calls:
            raise BtufError(f"{where}: recursive SubTree: {' → '.join(calls + (target,))}")
        if list(element):
            raise BtufError(f"{where}: <SubTree ID={target!r}> must not have children")
        dropped = sorted(k for k in element.keys() if k != "ID" and not k.startswith("_btuf_"))
        if dropped and not self.from_btuf:
            self.note(f"SubTree {target} ({where}): {', '.join(dropped)} left out (btuf has no blackboard "
                      "ports to remap, and the inlined tree no node of its own to name)")
        tree_element, tree_document = self.trees[target]
        return self.node(list(tree_element)[0], tree_document, depth + 1, calls + (target,))

    def check_scripts(self, element, where: str) -> None:
        for key in element.keys():
            if key in mapping.SCRIPT_ATTRIBUTES:
                self.problem("pre/post-condition scripts (left out)", key, where)

    def fields(self, tag: str, hint, element, children: list, where: str, mine: bool) -> dict:
        """btuf's fields for one element (its children aside)."""
        instance = element.get("name")
        if mine:
            return self.own_fields(tag, element, children, where)
        if tag in ("Sequence", "ReactiveSequence", "Fallback", "ReactiveFallback"):
            kind = "sequence" if tag.endswith("Sequence") else "fallback"
            self.only_ports(element, tag, (), where)
            return {"kind": kind, "name": instance or kind, "label": instance, "memory": not tag.startswith("Reactive")}
        if tag == "Parallel":
            return self.parallel(element, children, where, instance)
        if tag in ("AlwaysSuccess", "AlwaysFailure"):
            kind = "sequence" if tag == "AlwaysSuccess" else "fallback"
            self.only_ports(element, tag, (), where)
            return {"kind": kind, "name": instance or tag, "label": instance or tag,
                    "memory": True if kind == "sequence" else False}
        if tag in mapping.TAG_DECORATORS:
            return self.decorator(tag, element, children, where, instance)
        if tag in BUILTIN or children:
            return self.placeholder(tag, hint, element, children, where, "node types")
        return self.leaf(tag, hint, element, where, instance)

    def own_fields(self, tag: str, element, children: list, where: str) -> dict:
        """A node btuf exported: its fields exactly as they were."""
        kind = element.get("_btuf_kind")
        if kind is None:
            if tag in ("Sequence", "ReactiveSequence"):
                kind = "sequence"
            elif tag in ("Fallback", "ReactiveFallback"):
                kind = "fallback"
            elif tag == "Parallel":
                kind = "parallel"
            elif tag in mapping.TAG_DECORATORS:
                kind = "decorator"
            elif element.get("_btuf_role") == "placeholder":
                return self.placeholder(tag, None, element, children, where, "node types")
            else:
                return self.leaf(tag, None, element, where, element.get("name"), own=True)
        fields: dict = {"kind": kind}
        if kind == "decorator":
            fields["name"] = mapping.TAG_DECORATORS[tag]
            if element.get("name") is not None:
                fields["label"] = element.get("name")
            if element.get("_btuf_params") is None:
                fields["params"] = self.decorator(tag, element, children, where, None, own=True).get("params", {})
        else:
            fields["name"] = element.get("name", "")
            if element.get("_btuf_label") is not None:
                fields["label"] = element.get("_btuf_label")
        self.own_extras(fields, element, where)
        return fields

    def own_extras(self, fields: dict, element, where: str) -> None:
        for key in ("role", "plugin", "source"):
            if element.get(f"_btuf_{key}") is not None:
                fields[key] = element.get(f"_btuf_{key}")
        memory = element.get("_btuf_memory")
        if memory is not None:
            fields["memory"] = memory == "true"
        policy = element.get("_btuf_policy")
        if policy is not None:
            fields["policy"] = int(policy) if policy.isdigit() else policy
        params = element.get("_btuf_params")
        if params is not None:
            value = schema.json_value(params, f"{where}: _btuf_params")
            if not isinstance(value, dict):
                raise BtufError(f"{where}: _btuf_params must be a JSON object")
            fields["params"] = value

    def only_ports(self, element, tag: str, allowed: tuple, where: str) -> dict:
        """The ports of a built-in node; any other port is a problem (BT.CPP refuses it too)."""
        ports = {k: v for k, v in element.items() if k[:1].isalpha() and k not in ("name", "ID")}
        for key in ports:
            if key not in allowed:
                self.problem("ports the node does not declare", f"{tag}.{key}", where)
        return ports

    def parallel(self, element, children: list, where: str, instance) -> dict:
        ports = self.only_ports(element, "Parallel", ("success_count", "failure_count"), where)
        try:
            counts = int(ports.get("success_count", "-1")), int(ports.get("failure_count", "1"))
        except ValueError:
            counts = None
        policy = mapping.parallel_policy(*counts, len(children)) if counts else None
        if policy is None:
            return self.placeholder("Parallel", None, element, children, where, "node types",
                                    shown=f"Parallel success_count={ports.get('success_count', '-1')} "
                                          f"failure_count={ports.get('failure_count', '1')}")
        if len(children) > 1:
            self.note(f"Parallel ({where}): BT.CPP stops ticking the other children in the tick its count is "
                      "reached; btuf ticks every unfinished child, then decides")
        return {"kind": "parallel", "name": instance or "parallel", "label": instance, "policy": policy}

    def decorator(self, tag: str, element, children: list, where: str, instance, own: bool = False) -> dict:
        name = mapping.TAG_DECORATORS[tag]
        allowed = {"retry": ("num_attempts",), "repeat": ("num_cycles",), "timeout": ("msec",),
                   "one-shot": ("then_skip",)}.get(name, ())
        ports = self.only_ports(element, tag, allowed, where)
        params: dict = {}
        unsupported = None
        if name in mapping.COUNT_PORTS:
            count = port_value(ports.get(mapping.COUNT_PORTS[name], ""), "int")
            port = mapping.COUNT_PORTS[name]
            if count is None or count < 1:
                unsupported = f"{tag} {port}={ports[port]}" if port in ports else f"{tag} without {port}"
            params["count"] = count
            if not own:
                self.note(f"{tag} ({where}): BT.CPP wakes the tree after each attempt, so tickOnce() makes every "
                          "attempt of a child that finishes at once in one call; btuf makes one a tick")
        elif name == "timeout":
            msec = port_value(ports.get("msec", ""), "int")
            if msec is None or msec < 1:
                unsupported = f"Timeout msec={ports['msec']}" if "msec" in ports else "Timeout without msec"
            else:
                params["duration"] = msec / 1000
            if not own:
                self.note(f"Timeout ({where}): btuf counts simulated seconds, BT.CPP wall-clock milliseconds")
        elif name == "one-shot" and port_value(ports.get("then_skip", "true"), "bool") is not False:
            unsupported = "RunOnce then_skip=true (btuf has no SKIPPED status)"
        if unsupported is not None:
            return self.placeholder(tag, None, element, children, where, "node types", shown=unsupported)
        fields = {"kind": "decorator", "name": name, "params": params}
        if instance is not None:
            fields["label"] = instance
        return fields

    def leaf(self, tag: str, hint, element, where: str, instance, own: bool = False) -> dict:
        kind, entry = self.leaf_kind(tag, hint, element)
        ports = {k: v for k, v in element.items() if k[:1].isalpha() and k not in ("name", "ID")}
        fields: dict = {"kind": kind, "name": tag}
        if instance is not None and (own or instance != tag):
            fields["label"] = instance
        if not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", tag):
            return self.placeholder(tag, hint, element, [], where, "node types")
        for key, text in ports.items():
            if text.startswith("{") and text.endswith("}") and not own:
                self.note(f"{tag} ({where}): port {key}={text} is a blackboard entry in BT.CPP; btuf keeps it as text")
        if entry is None:
            self.problem("skills" if kind == "action" else "conditions", tag, where)
            model = self.models.get(tag, (None, {}))[1]
            fields["params"] = {k: _typed(v, model.get(k)) for k, v in ports.items()}
        else:
            declared = {p["name"]: p["type"] for p in entry.params}
            params = {}
            for key, text in ports.items():
                if key not in declared:
                    self.problem("ports the skill does not declare", f"{tag}.{key}", where)
                    params[key] = _typed(text, None)
                    continue
                value = port_value(text, declared[key])
                if value is None:
                    self.problem("port values of the wrong type", f"{tag}.{key}={text}", where)
                    value = text
                params[key] = value
            fields["params"] = params
        if own:
            self.own_extras(fields, element, where)
        return fields

    def leaf_kind(self, tag: str, hint, element):
        """action or condition, and the registry's entry: the registry knows best, then the file."""
        if self.registry is not None:
            plugin = element.get("_btuf_plugin")
            for kind, group in (("action", "skills"), ("condition", "conditions")):
                found = [e for e in self.registry.entries[group].get(tag, []) if plugin is None or e.plugin == plugin]
                if found:
                    return kind, found[0]
        return ("condition" if self.category(tag, hint) == "Condition" else "action"), None

    def category(self, tag: str, hint) -> str | None:
        """What the file says a node is: its explicit tag, its model, another explicit use, BT.CPP's own."""
        return hint or self.models.get(tag, (None,))[0] or self.categories.get(tag) or mapping.category(tag)

    def placeholder(self, tag: str, hint, element, children: list, where: str, problem: str | None,
                    shown: str | None = None) -> dict:
        """A node btuf cannot run, kept whole (tag, attributes) so that an export gives it back."""
        if problem is not None:
            self.problem(problem, shown or tag, where)
        params = {k: v for k, v in element.items() if k != "ID" and not k.startswith("_btuf_")}
        if children:
            kind = "sequence"
        else:
            kind = "condition" if self.category(tag, hint) == "Condition" else "action"
        return {"kind": kind, "name": re.sub(r"\W", "_", tag) if tag[:1].isalpha() else f"_{tag}", "label": tag,
                "role": "placeholder", "params": params}

    # --- problems and notes ---------------------------------------------------------

    def problem(self, what: str, name: str, where: str) -> None:
        places = self.problems.setdefault(what, {}).setdefault(name, [])
        if self.place(where) not in places:
            places.append(self.place(where))

    def note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

    def raise_problems(self) -> None:
        if not self.problems:
            return
        groups = []
        for what, names in self.problems.items():
            listed = ", ".join(f"{n} (line{'s' if len(lines) > 1 else ''} {', '.join(lines)})"
                               for n, lines in names.items())
            groups.append(f"{what}: {listed}")
        count = sum(len(names) for names in self.problems.values())
        if not self.allow_unknown:
            raise BtufError(f"{self.first.path}: {count} part(s) have no btuf counterpart - " + "; ".join(groups)
                            + " (--allow-unknown imports them as placeholders that `btuf run` reports)")
        self.notes.append("imported as placeholders that `btuf run` reports - " + "; ".join(groups))

    # --- ids and the tree ---------------------------------------------------------------

    def assemble(self, root_record: dict, main_element, name: str) -> Tree:
        counters: dict = {}
        structure = "free"
        if self.from_btuf:
            counters = _counters(main_element.get("_btuf_counters", ""), str(self.first.path))
            structure = main_element.get("_btuf_structure", "free")
        taken: set = set()
        for record in self.records:
            want = record["want"]
            if want is not None and (not ID_RE.match(want) or want in taken):
                self.note(f"{record['line']}: id {want!r} is {'taken' if want in taken else 'not a btuf id'}; "
                          "the node gets a new one")
                record["want"] = None
            elif want is not None:
                taken.add(want)
        if root_record["want"] is None and "R0" not in taken:
            root_record["want"] = "R0"
            taken.add("R0")

        def fresh(fields: dict) -> str:
            key = fields["kind"] if fields["kind"] in PREFIX else "action"
            prefix = PREFIX[key]
            number = counters.get(prefix, 0)
            while True:
                number += 1
                if f"{prefix}{number}" not in taken:
                    break
            counters[prefix] = number
            taken.add(f"{prefix}{number}")
            return f"{prefix}{number}"

        nodes: dict = {}
        for record in self.records:
            record["id"] = record["want"] or fresh(record["fields"])
        for record in self.records:
            fields = dict(record["fields"])
            if fields["kind"] in ("action", "condition"):
                fields.pop("memory", None)
            else:
                fields["children"] = tuple(c["id"] for c in record["children"])
            nodes[record["id"]] = Node(record["id"], **fields)
        tree = Tree(name, structure, root_record["id"], nodes, counters)
        if structure == "guided" and any(
                tree.nodes.get(node_id) is None or tree.nodes[node_id].role != role for node_id, role in _GUIDED.items()):
            self.note("the guided structure (R0, S0, F0, S1, I1, I0) is incomplete: imported as a free tree")
            tree = replace(tree, structure="free")
        return tree


def _typed(text: str, type_name: str | None):
    """A port of an unknown skill: the type its model gives, else as ``--param`` reads values."""
    if type_name is not None:
        value = port_value(text, type_name)
        if value is not None:
            return value
    from btuf_cli.document.params import parse_value

    return parse_value(text)


def _counters(text: str, where: str) -> dict:
    counters = {}
    for part in filter(None, text.split(",")):
        key, _, value = part.partition("=")
        if not key.isalpha() or not value.isdigit():
            raise BtufError(f"{where}: _btuf_counters must read like a=3,c=1, not {text!r}")
        counters[key] = int(value)
    return counters
