"""Bundles: one zip file with a tree and what it needs (``btuf pack``), unpacked on another
machine (``btuf unpack``).

A bundle holds the tree, the learned skills it uses (``skills/NAME.toml``), the scene files
its history's runs used (``scenes/NAME``), optionally its history and a world file, the
tree's BehaviorTree.CPP XML export (for robots without btuf) and ``manifest.json``: btuf's
version, the software in use (as a sweep's results file records it), what the tree needs
(``requirements.of``) and the SHA-256 and size of every other member.

A bundle is data. Unpacking runs no code from it and checks everything before it writes
anything: member names (no absolute path, no ``..``, no folder but skills/ and scenes/, no
repeats), member kinds (no link, no special file), sizes (declared and real, each member and
all together: a zip bomb is refused while it is read), the manifest against the members
(the same set, the same fingerprints), the tree, the learned skills, and the version of
every required plugin that is installed. The members then go into a new folder beside the
target, renamed into place in one step (``newfolder``), so a refused or interrupted unpack
leaves nothing.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import stat
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from btuf_cli import __version__
from btuf_cli.document import outputs, store
from btuf_cli.errors import BtufError
from btuf_cli.sharing import newfolder, requirements

FORMAT = "btuf-bundle"
VERSION = 1
SUFFIX = ".btuf"
MANIFEST = requirements.MANIFEST
#: Limits of what unpack reads: a member (as btuf reads any file), all of them, how many.
MAX_MEMBER_BYTES = store.MAX_FILE_BYTES
MAX_TOTAL_BYTES = 128 * 2**20
MAX_MEMBERS = 1000
FOLDERS = ("skills", "scenes")
_PART = re.compile(r"^[A-Za-z0-9_.][A-Za-z0-9_.+-]*\Z")
_DATE = (1980, 1, 1, 0, 0, 0)  # every member's time: the same inputs give the same bundle


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# --- pack ----------------------------------------------------------------------------


@dataclass
class Packed:
    members: dict = field(default_factory=dict)  # name in the bundle → bytes
    notes: list = field(default_factory=list)

    def add(self, name: str, data: bytes, what: str) -> None:
        if name in self.members or name == MANIFEST:
            raise BtufError(f"cannot pack {what} as {name}: the bundle has a member of that name already")
        self.members[name] = data


def pack(tree_path: Path, out: Path, registry, with_history: bool = False, world: Path | None = None) -> Packed:
    """Write the bundle of ``tree_path`` to ``out`` (atomically); what went in and the notes."""
    from btuf_cli.interchange import btcpp_xml
    from btuf_cli.plugins.registry import software

    if out.suffix != SUFFIX:
        raise BtufError(f"{out}: a bundle's name ends in {SUFFIX}")
    inputs = [(tree_path, "the tree"), (world, "the world file")]
    outputs.refuse(out, "the bundle", [(p, w) for p, w in inputs if p is not None])
    text = store.read_text(tree_path)
    tree = store.loads(text, str(tree_path))
    needs = requirements.of(tree, tree_path, registry)
    packed = Packed()
    packed.add(tree_path.name, text.encode("utf-8"), "the tree")
    for skill in needs["skills"]:
        if not skill["installed"]:
            raise BtufError(f"learned skill {skill['name']} (leaves {' '.join(skill['leaves'])}) is not found: "
                            "btuf cannot pack it (teach it, or put its file in skills/ beside the tree)")
        skill["file"] = _pack_file(packed, Path(skill["file"]), f"skills/{skill['name']}.toml", "learned-skill file")
    for scene in needs["scenes"]:
        if scene["plugin"] is None and scene["file"] is not None:
            scene["file"] = _pack_file(packed, Path(scene["file"]), f"scenes/{Path(scene['file']).name}", "scene file")
        elif scene["plugin"] is None:
            packed.notes.append(f"the scene file {scene['scene']} that the history's runs used is not there: "
                                "not packed")
    for plugin in needs["plugins"]:
        if not plugin["installed"]:
            packed.notes.append(f"plugin {plugin['plugin']} is not installed here: the manifest cannot say its version")
    history = None
    if with_history:
        source = store.sidecar(tree_path, "history")
        history = source.name
        packed.add(history, store.read_input(source, "history", "the tree has none yet", bounded=True), "the history")
    world_name = None
    if world is not None:
        if outputs.kind_of(world) != outputs.WORLD:
            raise BtufError(f"{world}: not a btuf world file (see `btuf run --world`)")
        world_name = world.name
        packed.add(world_name, store.read_input(world, "world file"), "the world file")
    export = None
    try:
        xml = btcpp_xml.to_text(btcpp_xml.export(tree, registry))
        export = f"{tree_path.stem}.xml"
        packed.add(export, xml.encode("utf-8"), "the BehaviorTree.CPP export")
    except BtufError as exc:
        packed.notes.append(f"no BehaviorTree.CPP export in the bundle: {exc}")
    manifest = {
        "format": FORMAT, "version": VERSION, "btuf": __version__, "tree": tree_path.name,
        "history": history, "world": world_name, "export": export,
        "software": software(registry.plugins),
        "requires": {"plugins": [{k: v for k, v in p.items() if k != "installed"} for p in needs["plugins"]],
                     "skills": [{k: v for k, v in s.items() if k != "installed"} for s in needs["skills"]],
                     "scenes": [{k: v for k, v in s.items() if k != "installed"} for s in needs["scenes"]]},
        "files": {name: {"sha256": _sha256(data), "size": len(data)} for name, data in sorted(packed.members.items())},
    }
    store.write_atomic(out, _zip({MANIFEST: (json.dumps(manifest, indent=2) + "\n").encode(), **packed.members}))
    return packed


def _pack_file(packed: Packed, source: Path, name: str, what: str) -> str:
    packed.add(name, store.read_input(source, what), f"{what} {source}")
    return name


def _zip(members: dict) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            info = zipfile.ZipInfo(name, _DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3
            info.external_attr = (stat.S_IFREG | 0o644) << 16
            archive.writestr(info, data)
    return buffer.getvalue()


# --- unpack --------------------------------------------------------------------------


@dataclass
class Unpacked:
    folder: Path
    tree: Path
    manifest: dict
    to_install: list = field(default_factory=list)  # requirements still missing here


def _member_name(info: zipfile.ZipInfo, where: str) -> str | None:
    """The member's checked name, None for a folder entry of skills/ or scenes/; BtufError
    for anything a bundle never holds."""
    name = info.filename
    kind = stat.S_IFMT(info.external_attr >> 16) if info.create_system == 3 else 0
    if kind == stat.S_IFLNK:
        raise BtufError(f"{where}: member {name!r} is a symbolic link; a bundle holds only plain files")
    if name.endswith("/") and kind in (0, stat.S_IFDIR) and name[:-1] in FOLDERS:
        return None
    if kind not in (0, stat.S_IFREG):
        raise BtufError(f"{where}: member {name!r} is not a plain file; a bundle holds only plain files")
    if name.startswith("/") or "\\" in name or re.match(r"^[A-Za-z]:", name):
        raise BtufError(f"{where}: member {name!r} has an absolute path; a bundle's paths stay inside its folder")
    parts = name.split("/")
    if any(part in ("", ".", "..") for part in parts):
        raise BtufError(f"{where}: member {name!r} leads outside the folder (empty, . or .. in its path)")
    if not all(_PART.match(part) for part in parts) or len(parts) > 2 or (len(parts) == 2 and parts[0] not in FOLDERS):
        raise BtufError(f"{where}: member {name!r} is no member a bundle has (files, skills/FILE, scenes/FILE)")
    if info.flag_bits & 0x1:
        raise BtufError(f"{where}: member {name!r} is encrypted")
    return name


def read_members(data: bytes, where: str) -> dict:
    """Every member's bytes, once each has passed the checks above; sizes are bounded as the
    members are declared and again as they decompress."""
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
        infos = archive.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError) as exc:
        raise BtufError(f"{where}: not a btuf bundle (not a zip file: {exc})") from None
    if len(infos) > MAX_MEMBERS:
        raise BtufError(f"{where}: {len(infos)} members (a bundle holds at most {MAX_MEMBERS})")
    names, total = [], 0
    for info in infos:
        name = _member_name(info, where)
        if name is None:
            continue
        if name in names or name.lower() in {n.lower() for n in names}:
            raise BtufError(f"{where}: member {name!r} is there twice")
        if info.file_size > MAX_MEMBER_BYTES:
            raise BtufError(f"{where}: member {name!r} is larger than {MAX_MEMBER_BYTES // 2**20} MB "
                            "(btuf's limit for a file it reads)")
        total += info.file_size
        if total > MAX_TOTAL_BYTES:
            raise BtufError(f"{where}: its members are larger than {MAX_TOTAL_BYTES // 2**20} MB together "
                            "(btuf's limit for a bundle)")
        names.append(name)
    members, total = {}, 0
    for info in infos:
        if info.filename not in names:
            continue
        chunks, size = [], 0
        try:
            with archive.open(info) as member:
                while chunk := member.read(2**20):
                    size += len(chunk)
                    total += len(chunk)
                    if size > min(info.file_size, MAX_MEMBER_BYTES) or total > MAX_TOTAL_BYTES:
                        raise BtufError(f"{where}: member {info.filename!r} decompresses to more than it declares "
                                        f"({info.file_size} bytes)")
                    chunks.append(chunk)
        except (zipfile.BadZipFile, ValueError, OSError, EOFError, NotImplementedError, RuntimeError) as exc:
            raise BtufError(f"{where}: member {info.filename!r} does not decompress to what it declares ({exc})") from None
        members[info.filename] = b"".join(chunks)
    return members


def _manifest(members: dict, where: str) -> dict:
    """The manifest, checked against the members: the same names, sizes and fingerprints."""
    raw = members.get(MANIFEST)
    if raw is None:
        raise BtufError(f"{where}: no {MANIFEST} (not a btuf bundle)")
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise BtufError(f"{where}: {MANIFEST} is not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise BtufError(f"{where}: {MANIFEST} is not a btuf bundle's manifest")
    if doc.get("version") != VERSION:
        raise BtufError(f"{where}: bundle version {doc.get('version')!r} (this btuf reads {VERSION})")
    files = doc.get("files")
    if not isinstance(files, dict) or not all(isinstance(v, dict) for v in files.values()):
        raise BtufError(f"{where}: {MANIFEST}: files must map each member to its sha256 and size")
    present = set(members) - {MANIFEST}
    for name in sorted(present - set(files)):
        raise BtufError(f"{where}: member {name!r} is not in the manifest")
    for name in sorted(set(files) - present):
        raise BtufError(f"{where}: the manifest lists {name!r}, which the bundle does not hold")
    for name in sorted(present):
        data, listed = members[name], files[name]
        if listed.get("sha256") != _sha256(data) or listed.get("size") != len(data):
            raise BtufError(f"{where}: member {name!r} does not match the manifest (its SHA-256 or size differs)")
    for key in ("tree", "history", "world", "export"):
        value = doc.get(key)
        if value is not None and (not isinstance(value, str) or value not in present or "/" in value):
            raise BtufError(f"{where}: {MANIFEST}: {key} names no file of the bundle")
    if doc.get("tree") is None:
        raise BtufError(f"{where}: {MANIFEST} names no tree")
    if doc.get("history") is not None and doc["history"] != f".{doc['tree']}.history":
        raise BtufError(f"{where}: {MANIFEST}: the history must be .{doc['tree']}.history")
    needs = doc.get("requires")
    if not isinstance(needs, dict) or not all(isinstance(needs.get(k, []), list) for k in ("plugins", "skills", "scenes")):
        raise BtufError(f"{where}: {MANIFEST}: requires must list plugins, skills and scenes")
    for key in ("skills", "scenes"):
        for item in needs.get(key, []):
            if not isinstance(item, dict) or (item.get("file") is not None and item.get("file") not in present):
                raise BtufError(f"{where}: {MANIFEST}: requires.{key} names a file the bundle does not hold")
    return doc


def _check_contents(members: dict, doc: dict, where: str) -> None:
    """The tree parses as a tree and every learned skill as a learned skill of its name."""
    from btuf_cli.document import schema
    from btuf_cli.learning import skillfile

    tree = doc["tree"]
    try:
        store.loads(members[tree].decode("utf-8"), f"{where}: {tree}")
    except UnicodeDecodeError:
        raise BtufError(f"{where}: {tree}: not a text file") from None
    skills = {s.get("file"): s.get("name") for s in doc["requires"]["skills"] if isinstance(s, dict)}
    for name in members:
        if not name.startswith("skills/"):
            continue
        try:
            text = members[name].decode("utf-8")
        except UnicodeDecodeError:
            raise BtufError(f"{where}: {name}: not a text file (a learned skill is TOML)") from None
        learned = skillfile.check(schema.toml_doc(text, f"{where}: {name}"), f"{where}: {name}")
        if name != f"skills/{learned['name']}.toml" or skills.get(name) != learned["name"]:
            raise BtufError(f"{where}: {name} teaches {learned['name']!r}, which the manifest does not say")


def _check_versions(doc: dict, registry, where: str) -> list:
    """What must still be installed; BtufError for an installed plugin whose version the
    bundle's tree does not accept."""
    installed = {p.name: p for p in registry.active()}
    missing = []
    for item in doc["requires"]["plugins"]:
        if not isinstance(item, dict) or not isinstance(item.get("plugin"), str):
            raise BtufError(f"{where}: {MANIFEST}: requires.plugins must name each plugin")
        spec = item.get("spec") if isinstance(item.get("spec"), str) else None
        info = installed.get(item["plugin"])
        if info is None:
            missing.append(item)
        elif not requirements.satisfies(info.version, spec):
            raise BtufError(f"{where}: the tree needs plugin {item['plugin']} {spec}, but {info.version} is installed "
                            f"here: {requirements.pip_command(item.get('distribution') or info.distribution, spec)}")
    return missing


def unpack(bundle: Path, folder: Path, registry) -> Unpacked:
    """Check ``bundle`` whole, then put its members into ``folder`` (new, or an empty folder)."""
    where = str(bundle)
    if outputs.same_file(bundle, folder):
        raise BtufError(f"{folder}: is the bundle itself")
    data = store.read_input(bundle, "bundle")
    members = read_members(data, where)
    doc = _manifest(members, where)
    _check_contents(members, doc, where)
    to_install = _check_versions(doc, registry, where)
    newfolder.check(folder)
    newfolder.write(folder, members)
    return Unpacked(folder, folder / doc["tree"], doc, to_install)
