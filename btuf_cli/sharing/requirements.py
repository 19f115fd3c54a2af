"""What a tree needs on another machine: the plugins its leaves record (with the
distribution and version installed here), the learned skills it uses (with the SHA-256
of their files) and the scenes its history's runs used.

The tree file does not say more than it always did (older btufs still read a shared
tree): all of this is worked out from the leaves, the history and what is installed, and
a bundle's ``manifest.json`` keeps it for the machine that unpacks the tree.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from btuf_cli.document import history, store
from btuf_cli.errors import BtufError

#: The bundle's manifest, kept beside the unpacked tree: run and check read it to say what to install.
MANIFEST = "manifest.json"
#: Plugins that btuf ships as distributions of their own.
KNOWN_DISTRIBUTIONS = {"pybullet": "btuf-pybullet"}
LEARNED = "learned"
BUILTIN = ("builtin", LEARNED)

_RELEASE = re.compile(r"^(\d+(?:\.\d+)*)")


def sha256_of(path: Path, what: str) -> str:
    return hashlib.sha256(store.read_input(path, what)).hexdigest()


def spec_for(version: str | None) -> str | None:
    """The version spec a tree made with ``version`` asks for: this major and minor release
    or later (``0.1.3`` → ``>=0.1``)."""
    found = _RELEASE.match(version or "")
    if not found:
        return None
    parts = found.group(1).split(".")
    return ">=" + ".".join((parts + ["0"])[:2])


def release(version: str) -> tuple[int, ...] | None:
    found = _RELEASE.match(version or "")
    return tuple(int(p) for p in found.group(1).split(".")) if found else None


def satisfies(version: str | None, spec: str | None) -> bool:
    """Whether an installed ``version`` meets ``spec`` (``>=X.Y``, the only form btuf writes;
    an unknown version or spec is not held against it)."""
    if not spec or version is None or not spec.startswith(">="):
        return True
    have, want = release(version), release(spec[2:])
    if have is None or want is None:
        return True
    width = max(len(have), len(want))
    return have + (0,) * (width - len(have)) >= want + (0,) * (width - len(want))


def _leaf_plugin(registry, node) -> str | None:
    """The plugin a leaf needs: the one it records, or the only one that provides its bare
    name (None where several simulators' plugins do: the run's simulator picks)."""
    if node.plugin is not None:
        return node.plugin
    kind = "skills" if node.kind == "action" else "conditions"
    owners = {e.plugin for e in registry.entries[kind].get(node.name, [])}
    return owners.pop() if len(owners) == 1 else None


def _runs(tree_path: Path) -> list[dict]:
    try:
        return [e for e in history.entries(tree_path) if e.get("op") == "run"]
    except BtufError:
        return []  # a damaged history: the tree's needs are still its leaves'


def scene_file(scene: str, tree_path: Path) -> Path | None:
    """The file a run's ``--scene`` named, as given (from the current folder), beside the tree,
    or in scenes/ beside it (where ``unpack`` puts a bundle's scene files)."""
    for path in (Path(scene), tree_path.parent / scene, tree_path.parent / "scenes" / Path(scene).name):
        if path.is_file():
            return path
    return None


def of(tree, tree_path: Path, registry) -> dict:
    """``{"plugins", "skills", "scenes"}``: what ``tree`` (read from ``tree_path``) needs,
    each with what is installed here (``installed``: false where it is not)."""
    from btuf_cli.plugins import learned

    leaves_of: dict[str, list[str]] = {}
    skills: dict[str, list[str]] = {}
    for node, _ in tree.walk():
        if not node.is_leaf:
            continue
        plugin = _leaf_plugin(registry, node)
        if plugin == LEARNED:
            skills.setdefault(node.name, []).append(node.id)
        elif plugin is not None:
            leaves_of.setdefault(plugin, []).append(node.id)
    scenes, simulators = [], []
    for run in _runs(tree_path):
        key = {"scene": run.get("scene"), "simulator": run.get("simulator")}
        if isinstance(key["scene"], str) and key not in scenes:
            scenes.append(key)
        if isinstance(key["simulator"], str) and key["simulator"] not in simulators:
            simulators.append(key["simulator"])
    for simulator in simulators:  # the plugin that provides a simulator the runs used
        for entry in registry.entries["simulators"].get(simulator, []):
            leaves_of.setdefault(entry.plugin, [])
    infos = {p.name: p for p in registry.plugins}
    plugins = []
    for name in sorted(leaves_of):
        info = infos.get(name)
        usable = info is not None and not info.error and not info.disabled
        distribution = info.distribution if info is not None and info.distribution else hint(name)[0]
        version = info.version if usable else None
        plugins.append({"plugin": name, "distribution": distribution, "version": version,
                        "spec": spec_for(version) or hint(name)[1], "installed": usable, "leaves": leaves_of[name]})
    files = dict(learned.loaded()[0])
    found = {doc["name"]: path for path, doc in files.items()}
    learned_skills = []
    for name in sorted(skills):
        path = found.get(name)
        item = {"name": name, "installed": path is not None, "leaves": skills[name], "file": path,
                "sha256": sha256_of(Path(path), "learned-skill file") if path else None,
                "simulator": files[path]["simulator"] if path else None}
        learned_skills.append(item)
    return {"plugins": plugins, "skills": learned_skills, "scenes": [_scene(s, tree_path, registry) for s in scenes]}


def _scene(used: dict, tree_path: Path, registry) -> dict:
    name, simulator = used["scene"], used["simulator"]
    for entry in registry.entries["scenes"].get(name, []):
        if entry.simulator == simulator:
            return {**used, "plugin": entry.plugin, "file": None, "sha256": None, "installed": True}
    path = scene_file(name, tree_path)
    return {**used, "plugin": None, "file": str(path) if path else None,
            "sha256": sha256_of(path, "scene file") if path else None, "installed": path is not None}


# --- what to install: the hint a missing plugin's message gives ----------------------------


def manifest_beside(tree_folder: Path) -> dict | None:
    """The manifest an unpacked bundle left beside its tree (None where there is none, or it is
    not one: it only adds hints, so a bad one is never an error)."""
    path = tree_folder / MANIFEST
    try:
        doc = json.loads(store.read_input(path, "manifest"))
    except (BtufError, ValueError, RecursionError):
        return None
    return doc if isinstance(doc, dict) and doc.get("format") == "btuf-bundle" else None


def hint(plugin: str) -> tuple[str | None, str | None]:
    """(distribution, version spec) to install for ``plugin``: from the manifest beside the
    command's tree, else what the registry cache saw installed, else the distributions btuf
    ships."""
    from btuf_cli.learning import skillfile
    from btuf_cli.plugins.registry import remembered_distributions

    for folder in skillfile.tree_folders():
        doc = manifest_beside(folder) or {}
        for item in (doc.get("requires") or {}).get("plugins") or []:
            if isinstance(item, dict) and item.get("plugin") == plugin and isinstance(item.get("distribution"), str):
                spec = item.get("spec")
                return item["distribution"], spec if isinstance(spec, str) and _SPEC.match(spec) else None
    distribution = remembered_distributions().get(plugin) or KNOWN_DISTRIBUTIONS.get(plugin)
    return distribution, None


_SPEC = re.compile(r"^>=\d+(\.\d+)*\Z")
_DISTRIBUTION = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*\Z")


def pip_command(distribution: str | None, spec: str | None) -> str | None:
    """``pip install 'btuf-pybullet>=0.1'``, quoted for a shell; None for a name pip would not take."""
    if not distribution or not _DISTRIBUTION.match(distribution):
        return None
    return f"pip install '{distribution}{spec}'" if spec else f"pip install {distribution}"


def unknown_simulator(simulator: str, registry) -> str:
    """The message for a simulator that is not installed: the distribution that brings it
    and its pip command, where btuf knows them (the plugin of that name)."""
    known = ", ".join(registry.names("simulators")) or "none"
    distribution, spec = hint(simulator)
    command = pip_command(distribution, spec)
    how = f" (it comes with the distribution {distribution}: {command})" if command else ""
    return f"unknown simulator {simulator!r}{how}; installed simulators: {known}"
