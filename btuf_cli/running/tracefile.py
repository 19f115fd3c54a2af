"""``btuf run --trace FILE``: every status change as JSON Lines, written as the episodes
end, so that a trace of 10⁶ episodes never sits in memory.

The lines go to a temporary file beside FILE, which replaces FILE when the run ends (a
reader never sees half a trace), in episode order whatever order worker processes
finish them in: an episode that ends early waits here only until those before it have.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from btuf_cli.errors import BAD_INPUT, BtufError


class TraceFile:
    """The trace of a run; ``keep`` also holds its lines (``--btlog`` writes them all at
    the end, which is why it is bounded). Without a path and ``keep``, it does nothing."""

    def __init__(self, path: Path | None, keep: bool = False):
        from btuf_cli.document import store

        self.path, self.keep = path, keep
        self.lines: list = []
        self.waiting: dict[int, list] = {}  # episodes that ended before an earlier one
        self.next = 0
        self.fd = self.tmp = None
        if path is not None:
            try:
                mode = path.stat().st_mode & 0o7777
            except OSError:
                mode = store.new_file_mode()
            self.fd, self.tmp = store.temporary_beside(path)
            os.fchmod(self.fd, mode)

    def add(self, index: int, lines) -> None:
        """The trace lines of episode ``index`` (0, 1, …)."""
        if self.fd is None and not self.keep:
            return
        self.waiting[index] = list(lines)
        while self.next in self.waiting:
            self._write(self.waiting.pop(self.next))
            self.next += 1

    def _write(self, lines: list) -> None:
        if self.keep:
            self.lines.extend(lines)
        if self.fd is None or not lines:
            return
        from btuf_cli.document import store

        data = "".join(json.dumps(line, ensure_ascii=False, separators=(",", ":")) + "\n" for line in lines)
        try:
            store.write_all(self.fd, data.encode("utf-8"))
        except OSError as exc:
            self.discard()
            raise BtufError(f"cannot write the trace: {self.path}: {exc.strerror}", BAD_INPUT) from None

    def finish(self) -> None:
        """Write what still waits (episodes after one that never ended) and put the file in place."""
        from btuf_cli.document import store

        for index in sorted(self.waiting):
            self._write(self.waiting.pop(index))
        if self.fd is None:
            return
        try:
            os.fsync(self.fd)
        except OSError as exc:
            self.discard()
            raise BtufError(f"cannot write the trace: {self.path}: {exc.strerror}", BAD_INPUT) from None
        os.close(self.fd)
        self.fd = None
        try:
            store.install(self.tmp, self.path)
        except BtufError as exc:
            store.discard(self.tmp)
            raise BtufError(f"cannot write the trace: {exc}", BAD_INPUT) from None

    def discard(self) -> None:
        """Leave FILE as it was (a run refused halfway)."""
        from btuf_cli.document import store

        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
            store.discard(self.tmp)
