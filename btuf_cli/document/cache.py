"""btuf's cache folder: disposable speed-ups, safe to delete at any time.

``BTUF_CACHE_DIR``, else ``$XDG_CACHE_HOME/btuf``, else ``~/.cache/btuf``. It holds the
registry that edit commands read (plugins.py) and parsed copies of large tree files:
TOML is the format people read, but parsing a 10,000-node file takes ~200 ms, while
the same data as JSON loads in ~10 ms. An entry is named by the text's length and
CRC-32 and holds the text itself, which a lookup compares in full, so a changed file
can never be served stale (and reading one needs no hashing library: loading
OpenSSL for SHA-256 alone costs a start 5-10 ms).
"""

from __future__ import annotations

import json
import os
import zlib
from pathlib import Path

#: Trees smaller than this parse faster than a cache lookup pays off.
PARSED_MIN_BYTES = 64 * 1024
#: How many parsed trees to keep (the oldest go first).
PARSED_KEEP = 32


def folder() -> Path:
    base = os.environ.get("BTUF_CACHE_DIR")
    if base:
        return Path(base)
    return Path(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")) / "btuf"


def write_json(path: Path, data) -> None:
    """Replace a cache file; a read-only or full disk only costs speed."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(data, separators=(",", ":")), encoding="utf-8")
        os.replace(tmp, path)
    except (OSError, TypeError, ValueError):  # TypeError: a value JSON cannot hold (a TOML date)
        pass


def fingerprint(text: str) -> str:
    """A text's length and CRC-32: a short name for it that needs no hashing library.
    Not unique, so cache entries also hold their text and a lookup compares it."""
    return f"{len(text)}-{zlib.crc32(text.encode('utf-8')):08x}"


def _parsed_path(text: str) -> Path:
    return folder() / "trees" / f"{fingerprint(text)}.json"


def parsed_tree(text: str):
    """The parsed document of a large tree text, if cached (else None)."""
    if len(text) < PARSED_MIN_BYTES:
        return None
    try:
        entry = json.loads(_parsed_path(text).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):  # a damaged entry only costs speed
        return None
    if not isinstance(entry, dict) or entry.get("text") != text:  # another text with the same CRC
        return None
    doc = entry.get("doc")
    return doc if isinstance(doc, dict) else None


def keep_parsed_tree(text: str, doc: dict) -> None:
    """Remember a large tree text's parsed document, and drop the oldest beyond PARSED_KEEP."""
    if len(text) < PARSED_MIN_BYTES:
        return
    path = _parsed_path(text)
    write_json(path, {"text": text, "doc": doc})
    try:
        entries = sorted(path.parent.glob("*.json"), key=lambda p: p.stat().st_mtime)
        for old in entries[:-PARSED_KEEP]:
            old.unlink(missing_ok=True)
    except OSError:
        pass
