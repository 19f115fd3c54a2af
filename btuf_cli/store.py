"""Reading and writing tree files: canonical TOML, atomic replacement, one lock per tree.

The same tree always serializes to the same bytes (nodes in tick order, fields in a
fixed order, no timestamps), so files diff well and rebuilds are byte-identical.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
from pathlib import Path

from . import cache
from .errors import BtufError
from .model import FORMAT_VERSION, Node, Tree, validate

# tomllib, tomli_w, tempfile and glob are imported where they are used: a command that
# only reads a cached large tree, or only writes, should not pay for the others.

HEADER = "# A btuf behaviour tree. Edit it with btuf commands; `btuf show` prints it.\n"
TOP_KEYS = ("format", "name", "structure", "root", "require_goal", "counters", "nodes")
NODE_FIELDS = {
    # field: the type(s) its value must have
    "kind": str,
    "name": str,
    "plugin": str,
    "role": str,
    "label": str,
    "memory": bool,
    "policy": (str, int),
    "source": str,
    "children": list,
    "params": dict,
}


def _node_table(node: Node) -> dict:
    table: dict = {"kind": node.kind, "name": node.name}
    for key in ("plugin", "role", "label", "memory", "policy", "source"):
        value = getattr(node, key)
        if value is not None:
            table[key] = value
    if not node.is_leaf:
        table["children"] = list(node.children)
    if node.params:
        table["params"] = {k: node.params[k] for k in sorted(node.params)}
    return table


def serialize(tree: Tree) -> tuple[str, dict]:
    """Canonical TOML text of a tree, and the document it parses back to."""
    doc = {
        "format": FORMAT_VERSION,
        "name": tree.name,
        "structure": tree.structure,
        "root": tree.root,
        **({"require_goal": tree.require_goal} if tree.require_goal is not None else {}),
        "counters": {k: tree.counters[k] for k in sorted(tree.counters)},
        "nodes": {node.id: _node_table(node) for node, _ in tree.walk()},
    }
    import tomli_w

    return HEADER + tomli_w.dumps(doc), doc


def dumps(tree: Tree) -> str:
    return serialize(tree)[0]


def loads(text: str, where: str = "tree") -> Tree:
    """Parse and validate tree text; every problem is a one-line BtufError.

    Large trees are parsed once and then read from btuf's cache (see cache.py)."""
    doc = cache.parsed_tree(text)
    if doc is None:
        import tomllib

        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise BtufError(f"{where}: not valid TOML: {exc}") from None
        cache.keep_parsed_tree(text, doc)
    return _from_doc(doc, where)


def _from_doc(doc: dict, where: str) -> Tree:
    if "format" not in doc or "nodes" not in doc:
        raise BtufError(f"{where}: not a btuf tree (no 'format' or 'nodes'; create one with `btuf new`)")
    version = doc["format"]
    if not isinstance(version, int) or version < 1:
        raise BtufError(f"{where}: 'format' must be a positive integer")
    if version > FORMAT_VERSION:
        raise BtufError(
            f"{where}: written by a newer btuf (format {version}); this btuf reads format "
            f"{FORMAT_VERSION} - upgrade btuf-cli"
        )
    unknown = sorted(set(doc) - set(TOP_KEYS))
    if unknown:
        raise BtufError(f"{where}: unknown key {unknown[0]!r}")
    for key in ("name", "structure", "root"):
        if not isinstance(doc.get(key), str):
            raise BtufError(f"{where}: {key!r} must be a string")
    require_goal = doc.get("require_goal")
    if require_goal is not None and not isinstance(require_goal, bool):
        raise BtufError(f"{where}: 'require_goal' must be true or false")
    counters = doc.get("counters", {})
    if not isinstance(counters, dict) or not all(isinstance(v, int) for v in counters.values()):
        raise BtufError(f"{where}: 'counters' must be a table of integers")
    if not isinstance(doc["nodes"], dict):
        raise BtufError(f"{where}: 'nodes' must be a table")
    nodes = {node_id: _parse_node(node_id, table, where) for node_id, table in doc["nodes"].items()}
    tree = Tree(doc["name"], doc["structure"], doc["root"], nodes, counters, require_goal)
    return validate(tree, where)


def _parse_node(node_id: str, table, where: str) -> Node:
    if not isinstance(table, dict):
        raise BtufError(f"{where}: nodes.{node_id} must be a table")
    for key, value in table.items():
        expected = NODE_FIELDS.get(key)
        if expected is None:
            raise BtufError(f"{where}: nodes.{node_id}: unknown key {key!r}")
        if not isinstance(value, expected) or (expected is not bool and isinstance(value, bool)):
            raise BtufError(f"{where}: nodes.{node_id}.{key} has the wrong type")
    for key in ("kind", "name"):
        if key not in table:
            raise BtufError(f"{where}: nodes.{node_id} has no {key!r}")
    fields = dict(table)
    children = fields.get("children")
    if children is not None:
        if not all(isinstance(c, str) for c in children):
            raise BtufError(f"{where}: nodes.{node_id}.children must list node ids")
        fields["children"] = tuple(children)
    params = fields.get("params")
    if params is not None and not all(isinstance(v, (bool, int, float, str)) for v in params.values()):
        raise BtufError(f"{where}: nodes.{node_id}.params values must be numbers, booleans or strings")
    return Node.restore(node_id, fields)


def read_text(path: Path, kind: str = "tree", hint: str | None = None) -> str:
    """A text file's contents, or a one-line BtufError saying what is wrong with it."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        what = "file" if kind == "tree" else f"{kind} file"
        raise BtufError(f"{path}: no such {what} ({hint or f'create it with `btuf new {path}`'})") from None
    except IsADirectoryError:
        raise BtufError(f"{path}: is a folder, not a {kind} file") from None
    except UnicodeDecodeError:
        raise BtufError(f"{path}: not a text file") from None
    except OSError as exc:
        raise BtufError(f"{path}: cannot read: {exc.strerror}") from None


def load(path: Path) -> Tree:
    return loads(read_text(path), str(path))


def write_atomic(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` so that a crash leaves the old or the new file."""
    data = text.encode("utf-8")
    folder = path.parent
    try:
        mode = path.stat().st_mode & 0o7777
    except FileNotFoundError:
        mode = new_file_mode()
    fd, tmp = temporary_beside(path)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    with contextlib.suppress(OSError):
        dir_fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def new_file_mode() -> int:
    """The permissions a newly created file gets (rw for all, less the umask): temporary
    files start at 0600, so a file that replaces nothing is given these."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def temporary_beside(path: Path) -> tuple[int, str]:
    """A new hidden temporary file in ``path``'s folder (so that it can replace ``path``
    atomically): its descriptor and name. Named so that ``locked`` can tidy it away."""
    import tempfile

    try:
        return tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise BtufError(f"{path.parent}: cannot write here: {exc.strerror}") from None


def sidecar(path: Path, suffix: str) -> Path:
    """A hidden file beside the tree: ``trees/.pick.toml.<suffix>``."""
    return path.with_name(f".{path.name}.{suffix}")


@contextlib.contextmanager
def locked(path: Path):
    """Serialize writers of one tree. flock is released by the kernel when a process
    dies, so a killed command never leaves a stale lock behind."""
    lock_path = sidecar(path, "lock")
    try:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        if exc.errno == errno.ENOENT:
            raise BtufError(f"{path.parent}: no such folder") from None
        raise BtufError(f"{path.parent}: cannot write here: {exc.strerror}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        _remove_stale_temporaries(path)
        yield
    finally:
        os.close(fd)


def _remove_stale_temporaries(path: Path) -> None:
    """Temporary files of a tree (and its history) that a killed writer left behind:
    whoever holds the tree's lock is its only writer, so any that exist are stale."""
    import glob

    for name in (path.name, sidecar(path, "history").name):
        for stale in path.parent.glob(f".{glob.escape(name)}.*.tmp"):
            with contextlib.suppress(OSError):
                stale.unlink()
