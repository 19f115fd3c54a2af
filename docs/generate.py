"""Regenerate what the documents show from real runs of btuf: console output, numbers in the
text, and pictures. `make docs` writes them; `make docs-check` (and tests/test_docs.py) fail
when a document differs from what btuf prints now, or was edited by hand.

The markup is HTML comments, which Markdown viewers do not show:

    <!-- docs: SESSION [lines=N] [slow] -->
    ```console
    $ btuf run trees/pick.toml
    SUCCESS (787 ticks, 26.20 s simulated, 0.49 s wall)
    ```

A ``console`` block after a marker: every ``$ COMMAND`` line is run with bash in the
session's folder, and the lines after it become what the command printed (stderr and
stdout, as a terminal shows them; ``lines=N`` keeps the first N of each, then ``…``).
A ``sh`` block after a marker is run as one script (``set -e``) and stays as written.
A marker left open runs the lines up to ``-->`` without showing them (set-up, pictures):

    <!-- docs: SESSION
    btuf render trees/pick.toml -o "$DOCS/img/pick.png"
    -->

and ``<!-- docs: SESSION value COMMAND -->TEXT<!-- /docs -->`` makes TEXT what COMMAND
prints (``field FILE KEY.KEY [FORMAT]`` prints a value of a JSON file).

A session is an empty folder of its own: the blocks of one document that name it run
there in document order, with btuf of this checkout first on PATH, ``$DOCS`` the docs
folder and ``$REPO`` the repository. Output is the same on every run but for wall-clock
times: where only those differ, the text already written is kept, so a regeneration
changes nothing. ``slow`` sessions (sweeps of hundreds of episodes) take minutes;
``--fast`` leaves them out and only checks that their text is the text last generated,
whose fingerprints ``docs/generated.json`` keeps.
"""

from __future__ import annotations

import argparse
import difflib
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field as dataclass_field
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
DOCUMENTS = ["README.md", "docs/tutorial.md", "docs/teaching.md", "docs/robustness.md", "docs/learning.md"]
FINGERPRINTS = "docs/generated.json"

MARKER = re.compile(r"^<!-- docs: (?P<head>[^>]*?) -->$")
OPEN_MARKER = re.compile(r"^<!-- docs: (?P<head>\S+(?: \S+)*)$")
VALUE = re.compile(r"<!-- docs: (?P<session>[\w-]+) value (?P<command>.*?) -->(?P<text>.*?)<!-- /docs -->")
FENCE = re.compile(r"^```(?P<kind>\w*)$")

#: What differs between two runs of the same commands: wall-clock durations and rates.
WALL_CLOCK = [
    re.compile(r"\d+(?:\.\d+)? s wall"),
    re.compile(r"\d+(?:\.\d+)? episodes/s"),
    re.compile(r"in \d+(?:\.\d+)? s\b"),
    re.compile(r"episodes, \d+(?:\.\d+)? s\b"),  # `btuf repair`: what one kept edit cost
    re.compile(r"\d+(?:\.\d+)? ms\b"),
    re.compile(r"\d+:\d\d (?:elapsed|remaining)"),
    re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d[+-]\d{4}"),  # `btuf log`: when each change was made
]

#: A shell function every session has: print a value of a JSON file, or of stdin for `-`
#: (`field run.json ticks`, `btuf log t.toml --json | tail -n 1 | field - ticks "{:,}"`).
FIELD = r'''field() { python3 -c '
import json, sys
value = json.load(sys.stdin if sys.argv[1] == "-" else open(sys.argv[1]))
for key in sys.argv[2].split("."):
    value = value[int(key) if isinstance(value, list) else key]
print(sys.argv[3].format(value) if len(sys.argv) > 3 else value)
' "$@"; }
'''


#: A short motion of the PyBullet arm (inverse kinematics, then physics), hashed. Floating
#: point differs between some machines (CPU-specific BLAS and libm kernels), and with it the
#: ticks a run takes; where this hash is not the one `make docs` recorded, `--check --fast`
#: checks the generated text against its fingerprints only.
PHYSICS = r"""
import hashlib, os, btuf_pybullet
from btuf_pybullet.world import World
world = World()
world.reset(os.path.join(os.path.dirname(btuf_pybullet.__file__), "scenes", "pick_place.toml"), 0)
position, orientation = world.robot.ee()
q, _ = world.robot.ik([position[0] + 0.1, position[1] - 0.05, position[2] + 0.1], orientation)
world.robot.command(q)
for _ in range(60):
    world.step()
print(hashlib.sha256(repr(list(world.robot.q()) + list(world.object_pose()[0])).encode()).hexdigest()[:16])
world.close()
"""


def physics_fingerprint() -> str:
    proc = subprocess.run([sys.executable, "-c", PHYSICS], capture_output=True, text=True)
    lines = proc.stdout.split()
    return lines[-1] if proc.returncode == 0 and lines else "unavailable"


class DocsError(Exception):
    """A block that could not be generated: a failing set-up command, a malformed marker."""


def masked(text: str) -> str:
    for pattern in WALL_CLOCK:
        text = pattern.sub("<wall>", text)
    return text


def keep_wall_clock(old: str, new: str) -> str:
    """``new``, but with the lines of ``old`` where the two differ only in wall-clock times."""
    old_lines, new_lines = old.split("\n"), new.split("\n")
    if len(old_lines) != len(new_lines):
        return new
    return "\n".join(o if masked(o) == masked(n) else n for o, n in zip(old_lines, new_lines))


def fingerprint(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class Session:
    """An empty folder where one document's blocks of one name run, in order."""

    name: str
    root: Path
    repo: Path
    folder: Path = dataclass_field(init=False)
    env: dict = dataclass_field(init=False)

    def __post_init__(self):
        self.folder = self.root / self.name
        self.folder.mkdir(parents=True)
        bin_dir = str(Path(sys.executable).parent)
        self.env = dict(os.environ, PATH=f"{bin_dir}:{os.environ.get('PATH', '')}", DOCS=str(self.repo / "docs"), REPO=str(self.repo),
                        BTUF_CACHE_DIR=str(self.root / f".cache-{self.name}"), NO_COLOR="1", COLUMNS="100",
                        TERM="dumb", PYTHONUNBUFFERED="1", PYTHONHASHSEED="0")
        for key in ("BTUF_RENDER", "BTUF_NO_PLUGINS", "BTUF_DEBUG", "BTUF_TRACE_HOOKS", "BTUF_SKILLS_PATH"):
            self.env.pop(key, None)

    def shell(self, script: str) -> tuple[int, str]:
        proc = subprocess.run(["bash", "-c", FIELD + script], cwd=self.folder, env=self.env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        out = proc.stdout.replace(f"{self.folder}/", "").replace(str(self.folder), ".")
        return proc.returncode, "\n".join(line.rstrip() for line in out.splitlines())

    def script(self, lines: list[str], where: str) -> None:
        code, out = self.shell("set -e\n" + "\n".join(lines))
        if code != 0:
            raise DocsError(f"{where}: the commands failed (exit {code}):\n{out[-3000:]}")


@dataclass
class Region:
    """Text the generator wrote, and where: ``document:session:n``."""

    key: str
    text: str


class Generator:
    def __init__(self, fast: bool, root: Path, repo: Path = REPO, run_nothing: bool = False):
        self.fast = fast
        self.run_nothing = run_nothing
        self.root = root
        self.repo = repo
        self.regions: list[Region] = []

    def document(self, path: Path, text: str) -> str:
        """The document ``text`` (of ``path``) with every generated part made again (or, in
        slow sessions under --fast, kept as it is)."""
        self.rel = path.relative_to(self.repo).as_posix()
        self.stem = path.stem
        self.sessions: dict[str, Session] = {}
        self.counters: dict[str, int] = {}
        lines = text.split("\n")
        self.slow = self._slow_sessions(lines)
        out: list[str] = []
        i = 0
        while i < len(lines):
            where = f"{self.rel}:{i + 1}"
            indent = lines[i][:len(lines[i]) - len(lines[i].lstrip(" "))]  # a block inside a list item
            opened = OPEN_MARKER.match(lines[i])
            marker = MARKER.match(lines[i][len(indent):])
            if opened and "-->" not in lines[i]:
                i = self._hidden(lines, i, opened["head"].split()[0], out, where)
            elif marker and " value " not in lines[i]:
                i = self._block(lines, i, indent, marker["head"].split(), out, where)
            else:
                out.append(VALUE.sub(lambda m: self._value(m, where), lines[i]))
                i += 1
        return "\n".join(out)

    def _session(self, name: str) -> Session | None:
        """The session of that name, started on first use; None for a slow one under --fast."""
        if self.run_nothing or (self.fast and name in self.slow):
            return None
        if name not in self.sessions:
            self.sessions[name] = Session(f"{self.stem}-{name}", self.root, self.repo)
        return self.sessions[name]

    def _key(self, name: str) -> str:
        self.counters[name] = self.counters.get(name, 0) + 1
        return f"{self.rel}:{name}:{self.counters[name]}"

    def _hidden(self, lines: list[str], i: int, name: str, out: list[str], where: str) -> int:
        """An open marker: run the lines up to `-->`, show nothing new; the next line's index."""
        end = lines.index("-->", i)
        out.extend(lines[i:end + 1])
        s = self._session(name)
        if s:
            s.script(lines[i + 1:end], where)
        return end + 1

    def _block(self, lines: list[str], i: int, indent: str, head: list[str], out: list[str], where: str) -> int:
        """A marker before a ```console block (made again) or a ```sh block (run, kept)."""
        name, options = head[0], dict(o.partition("=")[::2] for o in head[1:])
        fence = FENCE.match(lines[i + 1][len(indent):]) if i + 1 < len(lines) else None
        if not fence or fence["kind"] not in ("console", "sh"):
            raise DocsError(f"{where}: a docs marker must come right before a ```console or ```sh block")
        end = lines.index(indent + "```", i + 2)
        block = [line[len(indent):] for line in lines[i + 2:end]]
        s = self._session(name)
        if fence["kind"] == "sh":
            if s:
                s.script(block, where)
            out.extend(lines[i:end + 1])
            return end + 1
        text = "\n".join(block)
        made = keep_wall_clock(text, self._console(s, block, options, where) if s else text)
        self.regions.append(Region(self._key(name), made))
        shown = [indent + line if line else line for line in made.split("\n")] if made else []
        out.extend(lines[i:i + 2] + shown + [indent + "```"])
        return end + 1

    @staticmethod
    def _slow_sessions(lines: list[str]) -> set[str]:
        names = set()
        for line in lines:
            m = MARKER.match(line.lstrip(" ")) or OPEN_MARKER.match(line)
            if m and "slow" in m["head"].split()[1:]:
                names.add(m["head"].split()[0])
        return names

    @staticmethod
    def _commands(block: list[str]) -> list[list[str]]:
        """The block's commands, each as shown: a `$ ` line and its `> ` continuation lines."""
        commands: list[list[str]] = []
        for line in block:
            if line.startswith("$ "):
                commands.append([line])
            elif line.startswith("> ") and commands and commands[-1][-1].endswith("\\"):
                commands[-1].append(line)
        return commands

    def _console(self, s: Session, block: list[str], options: dict, where: str) -> str:
        """The block's commands, each followed by what it prints now."""
        commands = self._commands(block)
        if not commands:
            raise DocsError(f"{where}: a console block needs `$ command` lines")
        # lines=N keeps N lines of every command's output; lines=N,-,M one count per command (- all).
        limits = (options.get("lines") or "-").split(",")
        made: list[str] = []
        for n, shown_command in enumerate(commands):
            limit = limits[n] if len(limits) > 1 else limits[0]
            _, out = s.shell("\n".join(line[2:] for line in shown_command))  # any exit: FAILURE is shown
            shown = out.split("\n") if out else []
            if limit != "-" and len(shown) > int(limit):
                shown = shown[:int(limit)] + ["…"]
            made.extend(shown_command + shown)
        return "\n".join(made)

    def _value(self, m: re.Match, where: str) -> str:
        """A value in the text: what its command prints now."""
        text, s = m["text"], self._session(m["session"])
        if s is not None:
            code, out = s.shell(m["command"])
            if code != 0:
                raise DocsError(f"{where}: `{m['command']}` failed (exit {code}): {out[-500:]}")
            text = out.strip() if masked(out.strip()) != masked(text) else text
        self.regions.append(Region(self._key(m["session"]), text))
        return f"<!-- docs: {m['session']} value {m['command']} -->{text}<!-- /docs -->"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 when a document is stale")
    parser.add_argument("--fast", action="store_true", help="leave slow sessions out (their text is only "
                        "checked against its fingerprints)")
    parser.add_argument("--repo", type=Path, default=REPO, help="the repository whose documents to make")
    parser.add_argument("documents", nargs="*", help="documents to regenerate (default: all)")
    args = parser.parse_args(argv)
    repo = args.repo.resolve()
    fingerprints = repo / FINGERPRINTS
    if args.fast and not args.check:
        parser.error("--fast only checks: `make docs` regenerates every session")
    paths = [repo / d for d in (args.documents or DOCUMENTS) if (repo / d).exists()]
    recorded = json.loads(fingerprints.read_text()) if fingerprints.exists() else {}
    physics = physics_fingerprint() if args.fast or not args.check else None  # what --fast and writing use
    other_machine = args.fast and recorded.get("physics", physics) != physics
    if other_machine:
        print(f"docs: this machine's physics ({physics}) is not the one that made the documents "
              f"({recorded['physics']}): checking the generated text against its fingerprints only", file=sys.stderr)
    root = Path(tempfile.mkdtemp(prefix="btuf-docs-"))
    stale = []
    try:
        generator = Generator(args.fast, root, repo, run_nothing=other_machine)
        made, read = {}, {}
        for path in paths:
            print(f"docs: {path.relative_to(repo)}", file=sys.stderr)
            read[path] = path.read_text()
            made[path] = generator.document(path, read[path])
    except DocsError as exc:
        print(f"docs: error: {exc}", file=sys.stderr)
        return 2
    finally:
        shutil.rmtree(root, ignore_errors=True)
    prints = {r.key: fingerprint(r.text) for r in generator.regions}
    for region in generator.regions:
        if args.check:
            if recorded.get(region.key) != prints[region.key]:
                stale.append(f"{region.key}: not the text last generated (edited by hand? run `make docs`)")
    edited = [str(path.relative_to(repo)) for path in paths if path.read_text() != read[path]]
    if edited:  # writing now would undo those edits
        print(f"docs: error: {', '.join(edited)} changed while the sessions ran; nothing was written "
              "(the edits are kept): run it again", file=sys.stderr)
        return 1
    for path, text in made.items():
        old = read[path]
        if text != old:
            rel = str(path.relative_to(repo))
            if args.check:
                diff = difflib.unified_diff(old.splitlines(), text.splitlines(), rel, f"{rel} (now)", lineterm="", n=1)
                stale.append("\n".join(diff))
            else:
                path.write_text(text)
                print(f"docs: wrote {rel}", file=sys.stderr)
    if args.check:
        for line in stale:
            print(line, file=sys.stderr)
        return 1 if stale else 0
    done = {str(path.relative_to(repo)) for path in paths}
    kept = {key: value for key, value in recorded.items() if key.split(":")[0] not in done}
    fingerprints.write_text(json.dumps(dict(sorted({**kept, **prints, "physics": physics}.items())), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
