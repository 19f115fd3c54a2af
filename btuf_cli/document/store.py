"""Reading and writing tree files: canonical TOML, atomic replacement, one lock per tree.

The same tree always serializes to the same bytes (nodes in tick order, fields in a
fixed order, no timestamps), so files diff well and rebuilds are byte-identical.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import stat
from pathlib import Path

from btuf_cli.document import cache
from btuf_cli.errors import BtufError
from btuf_cli.document.model import FORMAT_VERSION, IGNORE_RE, Node, Tree, validate

# tomllib, tomli_w, tempfile and glob are imported where they are used: a command that
# only reads a cached large tree, or only writes, should not pay for the others.

HEADER = "# A btuf behaviour tree. Edit it with btuf commands; `btuf show` prints it.\n"
TOP_KEYS = ("format", "name", "structure", "root", "require_goal", "check", "counters", "nodes")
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
    }
    if tree.ignore:  # only when set, so files without it keep every byte
        doc["check"] = {"ignore": list(tree.ignore)}
    doc["counters"] = {k: tree.counters[k] for k in sorted(tree.counters)}
    doc["nodes"] = {node.id: _node_table(node) for node, _ in tree.walk()}
    import tomli_w

    return HEADER + tomli_w.dumps(doc), doc


def dumps(tree: Tree) -> str:
    return serialize(tree)[0]


def loads(text: str, where: str = "tree") -> Tree:
    """Parse and validate tree text; every problem is a one-line BtufError.

    Large trees are parsed once and then read from btuf's cache (see cache.py)."""
    doc = cache.parsed_tree(text)
    if doc is None:
        from btuf_cli.document import schema

        doc = schema.toml_doc(text, where)
        cache.keep_parsed_tree(text, doc)
    return _from_doc(doc, where)


def _from_doc(doc: dict, where: str) -> Tree:
    if "format" not in doc or "nodes" not in doc:
        raise BtufError(f"{where}: not a btuf tree (no 'format' or 'nodes'; create one with `btuf new`)")
    version = doc["format"]
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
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
    tree = Tree(doc["name"], doc["structure"], doc["root"], nodes, counters,
                ignore=_parse_check(doc.get("check"), where), require_goal=require_goal)
    return validate(tree, where)


def _parse_check(table, where: str) -> tuple[str, ...]:
    """The ``[check]`` table: ``ignore``, a list of ``RULE`` or ``RULE@NODE`` (btuf check)."""
    if table is None:
        return ()
    if not isinstance(table, dict):
        raise BtufError(f"{where}: 'check' must be a table")
    unknown = sorted(set(table) - {"ignore"})
    if unknown:
        raise BtufError(f"{where}: check: unknown key {unknown[0]!r}")
    ignore = table.get("ignore", [])
    if not isinstance(ignore, list) or not all(isinstance(item, str) and IGNORE_RE.match(item) for item in ignore):
        raise BtufError(f"{where}: check.ignore must list rule ids, each optionally @NODE (like 'no-goal@F0')")
    return tuple(ignore)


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


@contextlib.contextmanager
def reading(path: Path, what: str, hint: str | None = None, folder: str | None = None):
    """Turn a failed read of an input file into a one-line BtufError naming ``what`` it should
    be (a missing one with ``hint`` on what to do; a folder as ``folder``, by default ``what``)."""
    try:
        yield
    except FileNotFoundError:
        raise BtufError(f"{path}: no such {what}" + (f" ({hint})" if hint else "")) from None
    except IsADirectoryError:
        raise BtufError(f"{path}: is a folder, not a {folder or what}") from None
    except OSError as exc:
        raise BtufError(f"{path}: cannot read: {exc.strerror or exc}") from None


#: The largest file btuf reads (a tree, an import, a demonstration, a world…): far above
#: any real one, so that a huge or endless input is refused instead of filling memory.
MAX_FILE_BYTES = 64 * 2**20


def open_input(path: Path, what: str, hint: str | None = None, folder: str | None = None) -> int:
    """A descriptor of an input file, open for reading, once it is known to be a plain file:
    a device (/dev/zero), a pipe or a socket would never end or never answer, so it is
    refused before a byte is read (opened with O_NONBLOCK, so that even a FIFO without a
    writer cannot block the open). Missing files and folders are one line as ``reading``
    says them; the caller closes the descriptor."""
    import stat

    with reading(path, what, hint, folder):
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        try:
            mode = os.fstat(fd).st_mode
            if stat.S_ISDIR(mode):
                raise IsADirectoryError(errno.EISDIR, "is a folder")
            if not stat.S_ISREG(mode):
                raise BtufError(f"{path}: is not a plain file (a device, a pipe or a socket); btuf reads only "
                                "plain files")
        except BaseException:
            os.close(fd)
            raise
    return fd


def read_input(path: Path, what: str, hint: str | None = None, folder: str | None = None,
               bounded: bool = True) -> bytes:
    """An input file's bytes (a tree, a demonstration, a key script, an XML file…), every
    reader's one way in: a plain file only (``open_input``), and one of at most
    MAX_FILE_BYTES (unless not ``bounded``: btuf's own history)."""
    fd = open_input(path, what, hint, folder)
    try:
        with reading(path, what, hint, folder):
            chunks, size = [], 0
            while not bounded or size <= MAX_FILE_BYTES:
                chunk = os.read(fd, 2**20 if not bounded else min(2**20, MAX_FILE_BYTES + 1 - size))
                if not chunk:
                    return b"".join(chunks)
                chunks.append(chunk)
                size += len(chunk)
    finally:
        os.close(fd)
    raise BtufError(f"{path}: larger than {MAX_FILE_BYTES // 2**20} MB (btuf's limit for a file it reads)")


def read_text(path: Path, kind: str = "tree", hint: str | None = None) -> str:
    """A text file's contents, or a one-line BtufError saying what is wrong with it."""
    what = "file" if kind == "tree" else f"{kind} file"
    data = read_input(path, what, hint or f"create it with `btuf new {path}`", folder=f"{kind} file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise BtufError(f"{path}: not a text file") from None
    return text.replace("\r\n", "\n").replace("\r", "\n")  # universal newlines, as text mode reads


def load(path: Path) -> Tree:
    return loads(read_text(path), str(path))


def target(path: Path) -> Path:
    """The file a write changes: a symbolic link's target, so that the link stays a link
    and the lock, history and rename all belong to the file it points at (a dangling
    link names the file that ``new`` creates)."""
    if path.is_symlink():
        return Path(os.path.realpath(path))
    return path


def refuse_read_only(path: Path, shown: Path, to: str) -> None:
    """A file without write permission is kept as it is (also for root, whom the kernel
    would let write): the mode says someone wanted it left alone."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return
    if not mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH):
        raise BtufError(f"{shown} is read-only; make it writable (chmod u+w) to {to}")


def os_error(path: Path | str, exc: OSError, doing: str) -> BtufError:
    """A failed file operation as one line: full disk, I/O error, permissions (exit 2)."""
    return BtufError(f"{path}: cannot {doing}: {exc.strerror or exc}")


def write_all(fd: int, data: bytes) -> None:
    """Write every byte of ``data`` to ``fd`` (a write may take fewer than it was given)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def write_atomic(path: Path, text: str | bytes) -> None:
    """Replace ``path`` with ``text`` (or bytes) so that a crash leaves the old or the new file."""
    tmp = prepare(path, text)
    try:
        install(tmp, path)
    except BaseException:
        discard(tmp)
        raise


def prepare(path: Path, text: str | bytes) -> str:
    """Write ``text`` into a new temporary file beside ``path`` (synced to disk, with
    ``path``'s permissions); ``install`` puts it in place, ``discard`` removes it."""
    data = text.encode("utf-8") if isinstance(text, str) else text
    try:
        mode = path.stat().st_mode & 0o7777
    except FileNotFoundError:
        mode = new_file_mode()
    except OSError as exc:
        raise os_error(path, exc, "read its permissions") from None
    fd, tmp = temporary_beside(path)
    try:
        try:
            write_all(fd, data)
            os.fsync(fd)
            os.fchmod(fd, mode)
        finally:
            os.close(fd)
    except BaseException as exc:
        discard(tmp)
        if isinstance(exc, OSError):
            raise os_error(path.parent, exc, f"write {path.name}") from None
        raise
    return tmp


def install(tmp: str, path: Path) -> None:
    """Rename a prepared file over ``path`` (atomic), then sync the folder so the rename
    itself survives a power cut."""
    try:
        os.replace(tmp, path)
    except OSError as exc:
        raise os_error(path, exc, "replace the file") from None
    with contextlib.suppress(OSError):
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def discard(tmp: str) -> None:
    with contextlib.suppress(OSError):
        os.unlink(tmp)


def fresh_beside(path: Path) -> Path:
    """Where a program that writes a file by its name (a simulator's picture, a video
    writer) writes ``path``: under its own name, in a new folder of btuf's beside it, so
    that no link or FIFO planted under a name it could guess is written through or
    waited on. ``install`` the file over ``path``, then ``drop_fresh``."""
    import tempfile

    return Path(tempfile.mkdtemp(prefix=".btuf-", dir=path.parent)) / path.name


def drop_fresh(fresh: Path) -> None:
    """Remove what ``fresh_beside`` made (and whatever is still in it)."""
    import shutil

    shutil.rmtree(fresh.parent, ignore_errors=True)


def new_file_mode() -> int:
    """The permissions a newly created file gets (rw for all, less the umask): temporary
    files start at 0600, so a file that replaces nothing is given these."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def temporary_beside(path: Path) -> tuple[int, str]:
    """A new hidden temporary file in ``path``'s folder (so that it can replace ``path``
    atomically): its descriptor and name, ``.NAME.XXXXXXXX.tmp``, which ``locked`` can
    tell apart from the temporaries of any other file."""
    import tempfile

    try:
        return tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except FileNotFoundError:
        raise BtufError(f"{path.parent}: no such folder") from None
    except OSError as exc:
        raise BtufError(f"{path.parent}: cannot write here: {exc.strerror}") from None


def sidecar(path: Path, suffix: str) -> Path:
    """A hidden file beside the tree: ``trees/.pick.toml.<suffix>``."""
    return path.with_name(f".{path.name}.{suffix}")


@contextlib.contextmanager
def locked(path: Path):
    """Serialize writers of one tree. flock is released by the kernel when a process
    dies, so a killed command never leaves a stale lock behind. The lock file is never
    followed through a symbolic link (O_NOFOLLOW), so a planted link cannot make btuf
    create or truncate a file elsewhere."""
    lock_path = sidecar(path, "lock")
    try:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    except OSError as exc:
        if exc.errno == errno.ENOENT:
            raise BtufError(f"{path.parent}: no such folder") from None
        if exc.errno == errno.ELOOP:
            raise BtufError(f"{lock_path}: is a symbolic link; btuf's lock file must be a plain file (remove it)") from None
        raise BtufError(f"{path.parent}: cannot write here: {exc.strerror}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        _remove_stale_temporaries(path)
        yield
    finally:
        os.close(fd)


def _remove_stale_temporaries(path: Path) -> None:
    """Temporary files of a tree (and its history) that a killed writer left behind:
    whoever holds the tree's lock is its only writer, so any that exist are stale. The
    pattern is exact (``.NAME.`` + mkstemp's eight characters + ``.tmp``), so the
    temporaries of ``NAME.v2`` or of a picture ``NAME.svg`` are never touched."""
    import re

    names = (path.name, sidecar(path, "history").name)
    pattern = re.compile(r"\.(?:%s)\.[a-z0-9_]{8}\.tmp\Z" % "|".join(re.escape(n) for n in names))
    try:
        candidates = os.listdir(path.parent)
    except OSError:
        return
    for name in candidates:
        if pattern.match(name):
            with contextlib.suppress(OSError):
                os.unlink(path.parent / name)
