"""A sweep's results file: JSON Lines, one line per finished episode, after a header line
that says which sweep it belongs to.

Append-only under the file's lock (``store.locked``: one sweep writes it at a time, and
the kernel drops the lock of a killed one); each line is written in one ``write`` and
synced, so a crash (kill -9, power loss) leaves at most a torn last line, which reading
ignores and the next append cuts off. ``--resume`` reads what is there (line by line: a file of any length) and runs the rest.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

from btuf_cli.document import store
from btuf_cli.errors import BtufError

FORMAT = 1


def read(path: Path) -> tuple[dict | None, list[dict], int]:
    """(header, records, length of the intact part in bytes); (None, [], 0) for no file.
    Holds every record: for a file of any length, ``scan``."""
    records: list[dict] = []
    header, _, good = scan(path, records.append)
    return header, records, good


def scan(path: Path, each) -> tuple[dict | None, int, int]:
    """Read the file line by line, handing each record to ``each`` and keeping none:
    (header, records, length of the intact part in bytes); (None, 0, 0) for no file."""
    try:
        handle = open(path, "rb")
    except FileNotFoundError:
        return None, 0, 0
    except OSError as exc:
        raise store.os_error(path, exc, "read the results file") from None
    header, count, good = None, 0, 0
    with handle:
        while True:
            try:
                line = handle.readline()
            except OSError as exc:
                raise store.os_error(path, exc, "read the results file") from None
            if not line.endswith(b"\n"):
                break  # the end, or a line torn by a crash
            try:
                item = json.loads(line)
            except (ValueError, UnicodeDecodeError):
                break
            if header is None:
                if not isinstance(item, dict) or item.get("btuf_sweep") != FORMAT:
                    raise BtufError(f"{path}: not a btuf sweep results file")
                header = item
            else:
                each(item)
                count += 1
            good += len(line)
    return header, count, good


def provenance(scene_path: str | None, registry) -> dict:
    """What a results file records beyond the command: the scene file's bytes (its SHA-256)
    and the versions of btuf and of every plugin loaded, so that ``--resume`` never pairs
    episodes of an edited scene or of other software with those already run."""
    from btuf_cli.running.world import scene_fingerprint

    software = {info.distribution or info.name: info.version for info in registry.plugins if not info.error}
    return {"scene_sha256": scene_fingerprint(scene_path), "software": dict(sorted(software.items()))}


class Finished:
    """Which episodes of a sweep's plan (numbered 0, 1, … in the order they are run) are
    done: every number below ``prefix``, and those in ``beyond``. Episodes end about in
    plan order, so ``beyond`` stays small however many are done."""

    def __init__(self):
        self.prefix = 0
        self.beyond: set[int] = set()

    def add(self, number: int) -> None:
        if number < self.prefix:
            return
        self.beyond.add(number)
        while self.prefix in self.beyond:
            self.beyond.remove(self.prefix)
            self.prefix += 1

    def __contains__(self, number: int) -> bool:
        return number < self.prefix or number in self.beyond

    def __len__(self) -> int:
        return self.prefix + len(self.beyond)

    def missing(self, planned: int):
        """The numbers not done, in order, as a generator."""
        number = self.prefix
        while number < planned:
            if number not in self.beyond:
                yield number
            number += 1


#: How a results file's header differs from this sweep's, part by part, in words.
_PARTS = {"trees": "other trees", "simulator": "another simulator", "scene": "another scene",
          "scene_sha256": "the scene file changed", "seed": "other seeds", "episodes": "another --episodes",
          "variation": "another variation", "max_ticks": "another --max-ticks", "timeout": "another --timeout"}


def differences(found: dict, wanted: dict) -> str:
    """Why a results file's header is not this sweep's: ``other trees; btuf-pybullet 0.1.0
    then, 0.2.0 now``."""
    said = [words for key, words in _PARTS.items() if found.get(key) != wanted.get(key)]
    if "software" not in found:
        said.append("written by an earlier btuf")
    else:
        then, now = found["software"], wanted["software"]
        said += [f"{name} {then.get(name) or 'absent'} then, {now.get(name) or 'absent'} now"
                 for name in sorted(set(then) | set(now)) if then.get(name) != now.get(name)]
    return "; ".join(said) or "its header differs"


class Appender:
    """Appends records to an open results file (inside ``store.locked``)."""

    def __init__(self, path: Path, header: dict, keep: int):
        """Start after the first ``keep`` intact bytes (cutting off a torn line), writing
        ``header`` first when the file is new. Opened now, so that a folder it cannot be
        written in is an error before any episode runs."""
        self.path = path
        self.created = not os.path.lexists(path)
        try:
            self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, store.new_file_mode())
            os.ftruncate(self.fd, keep)
            os.lseek(self.fd, keep, os.SEEK_SET)
        except OSError as exc:
            raise store.os_error(path, exc, "write the results file") from None
        if keep == 0:
            self.add(header)
        self.header_end = os.lseek(self.fd, 0, os.SEEK_CUR)

    def add(self, record: dict) -> None:
        line = (json.dumps(record, ensure_ascii=False, sort_keys=True, separators=(",", ":")) + "\n").encode()
        try:
            view = memoryview(line)
            while view:
                view = view[os.write(self.fd, view):]
            os.fsync(self.fd)
        except OSError as exc:
            raise store.os_error(self.path, exc, "write the results file") from None

    def close(self) -> None:
        """Close the file; one this sweep created that holds no episode is removed, so a
        sweep that never started (a cluster out of reach, Ctrl-C at once) leaves nothing
        that a second try would have to --resume. What the file holds decides, not a
        count kept beside it: Ctrl-C may land between a line's write and any such count."""
        empty = os.fstat(self.fd).st_size <= self.header_end
        os.close(self.fd)
        if self.created and empty:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
