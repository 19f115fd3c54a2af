"""A sweep's results file: JSON Lines, one line per finished episode, after a header line
that says which sweep it belongs to.

Append-only under the file's lock (``store.locked``: one sweep writes it at a time, and
the kernel drops the lock of a killed one); each line is written in one ``write`` and
synced, so a crash (kill -9, power loss) leaves at most a torn last line, which reading
ignores and the next append cuts off. ``--resume`` reads what is there, line by line (a
file of any length, none of it held), and runs the rest: the file is not trusted, so every
other line is checked against the sweep's plan, and one that cannot be trusted (a field
wrong, an episode outside the plan or on an earlier line too) is refused with its line
number rather than counted or dropped.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from btuf_cli.document import schema, store
from btuf_cli.errors import BtufError, SimulatorError

FORMAT = 1


#: A finished episode's line: every field, as the sweep writes it.
FIELDS = ("tree", "cell", "episode", "seed", "vary", "result", "ticks", "sim_time", "failed_node", "reason",
          "goal_met", "world")
RESULTS = ("SUCCESS", "FAILURE")
_HEADER_START = b'{"btuf_sweep":'  # how every header line starts (its keys are sorted)


def _lines(path: Path):
    """(line number, line) of every complete line of the file, read as it is needed: a last
    line without its newline was torn by a crash mid-write and is left out, for the next
    append to cut off. No file: nothing."""
    if not (path.exists() or path.is_symlink()):
        return
    fd = store.open_input(path, "results file")
    with store.reading(path, "results file"), os.fdopen(fd, "rb") as handle:
        for number, line in enumerate(handle, 1):
            if not line.endswith(b"\n"):
                return
            yield number, line


def header(path: Path) -> tuple[dict | None, bool, int]:
    """(the header, whether a finished episode's line follows it, the header's length in
    bytes); (None, False, 0) for no file, an empty one, or only a header torn as its sweep
    started. Any other file is no results file: refused, never written over."""
    if not (path.exists() or path.is_symlink()):
        return None, False, 0
    fd = store.open_input(path, "results file")
    with store.reading(path, "results file"), os.fdopen(fd, "rb") as handle:
        first, following = handle.readline(), handle.readline()
    if not first.endswith(b"\n"):  # empty, or one line torn: a sweep killed as it started, or another file
        if first[:len(_HEADER_START)] != _HEADER_START[:len(first)]:
            raise BtufError(f"{path}: not a btuf sweep results file")
        return None, False, 0
    try:
        found = schema.json_value(first, str(path))
    except BtufError:
        found = None
    if not isinstance(found, dict) or found.get("btuf_sweep") != FORMAT:
        raise BtufError(f"{path}: not a btuf sweep results file")
    return found, following.endswith(b"\n"), len(first)


@dataclass(frozen=True)
class Plan:
    """What a sweep's records may say: how many trees, grid cells and episodes, each
    episode's seed (``seed`` + its index), the scene values a cell's episode draws
    (``drawn(cell, episode)``) and ``--max-ticks``."""

    trees: int
    cells: int
    episodes: int
    seed: int
    drawn: Callable[[int, int], dict]
    max_ticks: int | None = None

    def number(self, tree: int, cell: int, episode: int) -> int:
        """The episode's place in the order a sweep runs them: episode-major, so that an
        interrupted sweep holds paired results of every tree."""
        return (cell * self.episodes + episode) * self.trees + tree

    @property
    def planned(self) -> int:
        return self.trees * self.cells * self.episodes


def check_record(item, plan: Plan, at: str) -> dict:
    """One finished episode, checked field by field against the sweep's plan."""
    schema.fields(item, at, FIELDS)
    schema.whole(item["tree"], f"{at}: tree", 0, plan.trees - 1)
    cell = schema.whole(item["cell"], f"{at}: cell", 0, plan.cells - 1)
    episode = schema.whole(item["episode"], f"{at}: episode", 0, plan.episodes - 1)
    of = f"episode {episode}" + (f" of cell {cell}" if plan.cells > 1 else "")
    seed = item["seed"]
    if not isinstance(seed, int) or isinstance(seed, bool) or seed != plan.seed + episode:
        raise BtufError(f"{at}: seed: {schema.shown(seed)} is not the seed of {of} ({plan.seed + episode})")
    vary = item["vary"]
    if not isinstance(vary, dict) or not all(map(schema.is_number, vary.values())) or vary != plan.drawn(cell, episode):
        raise BtufError(f"{at}: vary: {schema.shown(vary)} is not what {of} draws")
    schema.choice(item["result"], f"{at}: result", RESULTS)
    schema.whole(item["ticks"], f"{at}: ticks", 0, plan.max_ticks)
    schema.number(item["sim_time"], f"{at}: sim_time", 0.0)
    schema.text(item["failed_node"], f"{at}: failed_node", none=True)
    schema.text(item["reason"], f"{at}: reason", none=True)
    schema.flag(item["goal_met"], f"{at}: goal_met", none=True)
    world = item["world"]
    if world is not None and not isinstance(world, dict):
        raise BtufError(f"{at}: world: {schema.shown(world)} is not a JSON object")
    if not schema.finite_data(world):
        raise BtufError(f"{at}: world: holds a number that is not finite")
    return item


def scan(path: Path, plan: Plan, each: Callable[[dict], None]) -> tuple[Finished, int]:
    """Check every finished episode's line of the file (after its header) against the plan,
    handing each to ``each`` and keeping none: (the plan's episodes done, the length of the
    intact part in bytes). A line that cannot be trusted — not JSON, a field wrong, an
    episode outside the plan, an episode an earlier line holds too (btuf writes each once)
    — is a BtufError naming the file and the line."""
    done, good = Finished(), 0
    for number, line in _lines(path):
        good += len(line)
        if number == 1:
            continue  # the header: ``header`` checks it
        at = f"{path} line {number}"
        if not line.strip():
            raise BtufError(f"{at}: an empty line (each line after the header is one finished episode)")
        item = check_record(schema.json_value(line, at), plan, at)
        place = plan.number(item["tree"], item["cell"], item["episode"])
        if place in done:
            cell = f" in cell {item['cell']}" if plan.cells > 1 else ""
            raise BtufError(f"{at}: episode {item['episode']} of tree {item['tree']}{cell} is on line "
                            f"{_first_line(path, plan, place)} too (a results file holds each episode once)")
        done.add(place)
        each(item)
    return done, good


def _first_line(path: Path, plan: Plan, place: int) -> int:
    """The number of the first line that holds the plan's episode ``place`` (read again only
    to say where, once a second one refused the file)."""
    for number, line in _lines(path):
        try:
            item = json.loads(line)
            if number > 1 and plan.number(item["tree"], item["cell"], item["episode"]) == place:
                return number
        except (ValueError, TypeError, KeyError):
            continue
    return 0


def written(record: dict, plan: Plan) -> dict:
    """``record`` as the sweep appends it, checked as ``--resume`` will read it back, so that
    btuf never writes a line it would refuse: an end state of the world that holds a number
    that is not finite (a simulation blown up) is kept as an error in its place; anything
    else wrong is the simulator's fault (exit 3)."""
    plain = json.loads(json.dumps(record))
    if not schema.finite_data(plain["world"]):
        plain["world"] = {"error": "the end state holds a number that is not finite"}
    try:
        return check_record(plain, plan, "the episode's results")
    except BtufError as exc:
        raise SimulatorError(f"episode with seed {record.get('seed')}: cannot be recorded: {exc}") from None


def provenance(scene_path: str | None, registry) -> dict:
    """What a results file records beyond the command: the scene file's bytes (its SHA-256)
    and the versions of btuf and of every plugin loaded, so that ``--resume`` never pairs
    episodes of an edited scene or of other software with those already run."""
    from btuf_cli.running.world import scene_fingerprint

    from btuf_cli.plugins.registry import software

    return {"scene_sha256": scene_fingerprint(scene_path), "software": software(registry.plugins)}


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
    elif not isinstance(found["software"], dict):
        said.append("no readable software versions")
    else:
        then, now = found["software"], wanted["software"]
        said += [f"{_word(name)} {_word(then.get(name))} then, {_word(now.get(name))} now"
                 for name in sorted(set(then) | set(now)) if then.get(name) != now.get(name)]
    return "; ".join(said) or "its header differs"


def _word(value) -> str:
    """A name or version from a header, as one line says it."""
    return schema.said(value) if value else "absent"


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
            store.write_all(self.fd, line)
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
