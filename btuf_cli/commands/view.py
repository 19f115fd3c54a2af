"""Human and JSON views of trees and plugins (rich is imported only here)."""

from __future__ import annotations

from btuf_cli.document.model import Node, Tree
from btuf_cli.text import markup

SYMBOL = {"sequence": "→", "fallback": "?", "parallel": "⇒"}


def label(node: Node) -> str:
    """A node in the thesis's vocabulary, without its id."""
    if node.kind == "decorator":
        options = ", ".join(f"{k}={v}" for k, v in sorted(node.params.items()))
        text = f"◇ {node.name}" + (f" ({options})" if options else "")
    elif node.kind in SYMBOL:
        text = f"{SYMBOL[node.kind]} {node.label or node.name}"
        if node.kind == "parallel":
            text += f" (success: {node.policy})"
    else:
        text = node.shown_name
        if node.label:
            text += f" ({node.label})"
        if node.params:
            text += " " + " ".join(f"{k}={_value(v)}" for k, v in sorted(node.params.items()))
    return text


def _value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def _note(node: Node) -> str:
    if node.role == "chained":
        return " chained"
    if node.role == "attached":
        return f" attached from {node.source}" if node.source else " attached"
    return ""


def as_json(tree: Tree) -> dict:
    """The tree as nested objects (built without recursion: trees may be thousands of levels deep)."""
    built: dict[str, dict] = {}
    for node, _ in tree.walk():
        data = {"id": node.id, "kind": node.kind, "name": node.display_name if node.is_leaf else node.name}
        for key in ("plugin", "role", "label", "memory", "policy", "source"):
            value = getattr(node, key)
            if value is not None:
                data[key] = value
        if node.params:
            data["params"] = dict(sorted(node.params.items()))
        data["children"] = []
        built[node.id] = data
    for node_id, data in built.items():
        data["children"] = [built[c] for c in tree.nodes[node_id].children]
    data = {"name": tree.name, "structure": tree.structure, "root": built[tree.root]}
    if tree.require_goal is not None:
        data["require_goal"] = tree.require_goal
    return data


def dumps_deep(data, indent: int = 2) -> str:
    """``json.dumps(data, indent=indent, ensure_ascii=False)`` without recursion, for
    trees thousands of levels deep (the standard encoder recurses once per level)."""
    import json

    out: list[str] = []
    # Each frame: (items left, closing bracket, depth, whether the container is a dict).
    stack: list = []

    def open_value(value, depth: int) -> None:
        if isinstance(value, dict) and value:
            out.append("{")
            stack.append((iter(value.items()), "}", depth + 1, True, [True]))
        elif isinstance(value, list) and value:
            out.append("[")
            stack.append((iter(value), "]", depth + 1, False, [True]))
        else:
            out.append(json.dumps(value, ensure_ascii=False))

    open_value(data, 0)
    while stack:
        items, closing, depth, is_dict, first = stack[-1]
        item = next(items, _END)
        if item is _END:
            stack.pop()
            out.append("\n" + " " * (indent * (depth - 1)) + closing)
            continue
        out.append(("" if first[0] else ",") + "\n" + " " * (indent * depth))
        first[0] = False
        if is_dict:
            key, item = item
            out.append(json.dumps(key, ensure_ascii=False) + ": ")
        open_value(item, depth)
    return "".join(out)


_END = object()


def print_tree(tree: Tree) -> None:
    from rich.console import Console
    from rich.tree import Tree as RichTree

    def text(node: Node) -> str:
        structural = node.role in ("root", "behaviour", "goal", "actions", "idle", "reset")
        style = "dim" if structural else ("bold" if node.kind in SYMBOL or node.kind == "decorator" else "")
        if node.kind == "condition":
            style = "cyan"
        body = markup(label(node))
        body = f"[{style}]{body}[/]" if style else body
        return f"{body} [dim]\\[{markup(node.id)}]{markup(_note(node))}[/]"

    root = tree.nodes[tree.root]
    from btuf_cli.document.settings import shown

    about = "; ".join([tree.structure, *shown(tree)])
    top = RichTree(f"[bold]{markup(tree.name)}[/] [dim]({markup(about)})[/]")
    stack = [(top.add(text(root)), root)]
    while stack:
        branch, node = stack.pop()
        for child_id in node.children:
            child = tree.nodes[child_id]
            stack.append((branch.add(text(child)), child))
    Console(highlight=False, soft_wrap=True).print(top)


# --- plugins and skills ---------------------------------------------------


def plugins_json(registry) -> list[dict]:
    """One object per plugin; ``incomplete`` lists its simulators that lack an Idler, and
    ``conflicts`` the names it shares with other plugins (``bare``: whose a bare name means)."""
    incomplete = set(registry.incomplete_simulators())
    conflicts = registry.conflicts()
    result = []
    for info in registry.plugins:
        sims = [s for s in info.provides.get("simulators", []) if s in incomplete]
        result.append({
            "name": info.name,
            "module": info.module,
            "distribution": info.distribution,
            "version": info.version,
            "builtin": info.builtin,
            "error": info.error,
            "disabled": info.disabled,
            "provides": info.provides,
            "incomplete": [f"simulator {s!r} has no Idler skill" for s in sims],
            "conflicts": [
                {"kind": c["kind"], "name": c["name"], "with": [p for p in c["plugins"] if p != info.name],
                 "bare": c["bare"]}
                for c in conflicts if info.name in c["plugins"]
            ],
        })
    return result


def print_plugins(registry) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table("plugin", "version", "provides", box=None, header_style="bold")
    for item in plugins_json(registry):
        version = item["version"] or ""
        if item["disabled"]:
            provides = "[yellow]disabled[/] (--disable-plugin or BTUF_DISABLE_PLUGINS): not loaded"
        elif item["error"]:
            provides = f"[red]broken: {markup(item['error'])}[/]"
        else:
            provides = "; ".join(f"{kind}: {', '.join(names)}" for kind, names in item["provides"].items()) or "nothing"
            provides = markup(provides)
            for note in item["incomplete"]:
                provides += f" [yellow](incomplete: {markup(note)})[/]"
        name = item["name"] + (" (built-in)" if item["builtin"] else "")
        table.add_row(markup(name), markup(version), provides)
    console = Console(highlight=False)
    console.print(table)
    conflicts = registry.conflicts()
    if conflicts:
        console.print("[bold]conflicts[/] (one name, several plugins; a tree's leaf keeps the plugin it was added with)")
    for c in conflicts:
        name, owners = c["name"], ", ".join(c["plugins"])
        if c["kind"] == "simulators":
            line = f"simulator {name} ({owners}): cannot be run until one of them is uninstalled"
        else:
            means = f"a bare {name} means {c['bare']}:{name}" if c["bare"] else f"a bare {name} is ambiguous"
            qualified = " or ".join(f"{p}:{name}" for p in c["plugins"])
            line = f"{c['kind'][:-1]} {name} ({owners}): {means}; write {qualified} to choose"
        console.print(f"  {markup(line)}", soft_wrap=True)


def skills_json(registry, simulator: str | None = None) -> dict:
    """Actions and conditions; ``bare``: whether an edit's bare name means this one (if not,
    type ``plugin:Name``)."""
    result = {}
    for kind in ("skills", "conditions"):
        items = []
        for name in registry.names(kind):
            for entry in registry.entries[kind][name]:
                if simulator and not entry.works_with(simulator):
                    continue
                data = entry.as_json()
                data.pop("kind", None)
                data.setdefault("params", [])
                data.setdefault("simulators", [])
                data["bare"] = registry.typed(kind, entry) == name
                items.append(data)
        result["actions" if kind == "skills" else "conditions"] = items
    return result


def print_skills(registry, simulator: str | None = None) -> None:
    """One entry per skill: its name as typed, then description, parameters and facts
    indented (readable at any terminal width, unlike a table of long names)."""
    from rich.console import Console

    console = Console(highlight=False)
    data = skills_json(registry, simulator)
    for title, items in (("Actions", data["actions"]), ("Conditions", data["conditions"])):
        console.print(f"[bold]{title}[/]")
        for item in items:
            name = ("" if item["bare"] else f"{item['plugin']}:") + item["name"] + ("?" if title == "Conditions" else "")
            where = ", ".join(item["simulators"]) or "any simulator"
            console.print(f"  [bold]{markup(name)}[/]  [dim](plugin {markup(item['plugin'])}; for {markup(where)})[/]")
            console.print(f"      {markup(item.get('description', ''))}")
            for p in item["params"]:
                help_text = f"  {p['help']}" if p.get("help") else ""
                allowed = param_range(p)
                allowed = f" ({allowed})" if allowed else ""
                console.print(f"      [cyan]{markup(p['name'])}[/]: {markup(p['type'])} = {markup(repr(p['default']))}"
                              f"{markup(allowed)}{markup(help_text)}")
            facts = "; ".join(f"{key} {', '.join(item[key])}" for key in ("requires", "achieves", "violates") if item.get(key))
            if item.get("skips_when_achieved"):
                facts += "; does nothing where its achieves hold already"
            if facts:
                console.print(f"      [dim]{markup(facts)}[/]", soft_wrap=True)


def param_range(param: dict) -> str:
    """What a parameter allows beyond its type: ``one of A, B``, ``0.05 to 4``, ``at least 0``."""
    if param.get("choices"):
        return "one of " + ", ".join(_value(c) for c in param["choices"])
    low, high = param.get("min"), param.get("max")
    if low is not None and high is not None:
        return f"{low} to {high}"
    if low is not None:
        return f"at least {low}"
    if high is not None:
        return f"at most {high}"
    return ""
