"""Fuzzing with hypothesis: random command lines, and random sequences of edits, undos,
hand damage to the tree and its history, and editors racing each other. Whatever
happens: no traceback, no exit 3 for bad input, no byte changed by a failed command,
undo byte-exact. ``make test`` runs a bounded number of examples; ``make fuzz`` many more
(HYPOTHESIS_PROFILE=fuzz)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from btuf_cli import cli

from btuf_cli.commands import view
from btuf_cli.document import history, params, store, transaction
from btuf_cli.errors import BtufError
from btuf_testing import run_btuf

settings.register_profile("default", max_examples=25, deadline=None, stateful_step_count=30,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.register_profile("fuzz", max_examples=2000, deadline=None, stateful_step_count=60,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

SKILLS = ["Wait", "SetFact", "RaiseError", "Idler", "NoSuchSkill", "wait", "builtin:Wait", "x:Wait", "Wa it"]
CONDITIONS = ["FactHolds", "FactHolds?", "NoSuch?", "Wait"]
NASTY = st.sampled_from(["", " ", "-1", "0", "1", "2", "99", "²", "1e999", "nan", "inf", "-0", "a\x1bb", "\x00",
                         "&nosuch;", "\\G", "'q'", "\"", "ticks=3", "ticks=x", "result=FAILURE", "=", "k=v=w",
                         "a1", "R0", "S1", "F0", "I0", "bc1", "c1", "p1", "sq1", "d1", "all", "one", "3"])
TEXT = st.one_of(NASTY, st.text(max_size=12))


def files(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and not p.name.endswith(".lock")}


def check(code: int, out: str, err: str) -> None:
    """What every command owes its user, whatever it was given."""
    assert "Traceback" not in err and "Traceback" not in out, err
    assert "internal error" not in err, err
    assert code in (0, 1, 2, 130), (code, err)
    if code == 2:
        assert err.startswith("btuf: error: ") and err.count("\n") == 1, err


# --- parsing ---------------------------------------------------------------------


@given(st.lists(TEXT, max_size=4))
def test_param_parsing_is_typed_or_one_error(pairs):
    try:
        parsed = params.parse(pairs)
    except BtufError as exc:
        assert "\n" not in str(exc)
        return
    assert all(isinstance(v, (bool, int, float, str)) for v in parsed.values())


@given(st.recursive(st.none() | st.booleans() | st.integers() | st.text(max_size=5) | st.floats(allow_nan=False),
                    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=3),
                    max_leaves=20))
def test_the_deep_json_writer_equals_the_standard_one(data):
    assert view.dumps_deep(data) == json.dumps(data, indent=2, ensure_ascii=False)


COMMAND_LINES = st.one_of(
    st.tuples(st.just("add-action"), st.sampled_from(SKILLS), st.lists(st.sampled_from(["--at", "--in", "--param", "-p", "--render"]) | TEXT, max_size=4)),
    st.tuples(st.just("add-condition"), st.sampled_from(CONDITIONS), st.lists(st.sampled_from(["--at", "--in", "--param"]) | TEXT, max_size=4)),
    st.tuples(st.just("add-node"), st.sampled_from(["sequence", "fallback", "parallel", "retry", "repeat", "timeout",
                                                   "inverter", "one-shot", "bogus"]),
              st.lists(st.sampled_from(["--in", "--at", "--label", "--memory", "--reactive", "--policy", "--count",
                                        "--duration"]) | TEXT, max_size=5)),
    st.tuples(st.just("chain"), st.just("--condition"), st.lists(st.sampled_from(["FactHolds", "--action", "Wait", "SetFact",
                                                                                   "--replace", "--at", "--in"]) | TEXT, max_size=6)),
    st.tuples(st.just("move"), st.sampled_from(["a1", "c1", "bc1", "c2", "bs1", "S1", "R0", "Wait", "I0", "nothing"]),
              st.lists(st.sampled_from(["--at", "--in", "--render", "0", "1", "2", "bc1", "S1", "F0", "a1", "R0"]) | TEXT,
                       max_size=4)),
    st.tuples(st.just("set"), st.sampled_from(["a1", "c1", "bc1", "a2", "S1", "R0", "tree", "Wait", "nothing"]),
              st.lists(st.sampled_from(["ticks=2", "result=FAILURE", "fact=x", "value=false", "name=n", "--unset",
                                        "ticks", "--label", "--memory", "--reactive", "--policy", "--count",
                                        "--duration", "label=x", "memory=true"]) | TEXT, max_size=4)),
    st.tuples(st.just("replace"), st.sampled_from(["a1", "c1", "c2", "a2", "bc1", "I0", "S1", "nothing"]),
              st.lists(st.sampled_from(SKILLS + CONDITIONS + ["--param", "ticks=1", "fact=y"]) | TEXT, max_size=3)),
    st.tuples(st.sampled_from(["remove", "undo", "redo", "show", "log", "stats", "render"]),
              st.sampled_from(["a1", "c1", "R0", "S1", "--force", "--json", "-o", "x.dot", "x.png", "-"]),
              st.lists(TEXT | st.sampled_from(["--json", "--force", "--trace", "--tick", "--episode", "-o"]), max_size=3)),
    st.tuples(st.just("run"), st.just("--simulator"), st.lists(st.sampled_from(["null", "--repeat", "--episodes", "--max-ticks",
                                                                              "--timeout", "--seed", "--jobs", "--trace",
                                                                              "--snapshot"]) | TEXT, max_size=5)),
)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz-base")
    tree = folder / "t.toml"
    for argv in (["new", tree], ["add-condition", tree, "FactHolds"], ["add-action", tree, "Wait"],
                 ["chain", tree, "--condition", "FactHolds", "--action", "SetFact"]):
        assert run_btuf(*argv)[0] == 0
    return folder


@given(line=COMMAND_LINES)
def test_random_command_lines_never_crash_or_change_files_on_failure(built, tmp_path_factory, line):
    folder = tmp_path_factory.mktemp("fuzz")
    shutil.copytree(built, folder, dirs_exist_ok=True)
    command, first, rest = line
    argv = [command, str(folder / "t.toml"), first, *rest]
    if command == "run":
        argv += ["--max-ticks", "50"]  # keep the null world's runs short
    before = files(folder)
    cwd = os.getcwd()
    os.chdir(folder)  # relative outputs land in the example's folder
    try:
        code, out, err = run_btuf(*argv)
    finally:
        os.chdir(cwd)
    check(code, out, err)
    if code == 2:
        assert files(folder) == before, argv


# --- world files ------------------------------------------------------------------------

JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.integers(min_value=2 ** 63 - 2) | st.floats() | TEXT,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(TEXT, inner, max_size=3), max_leaves=8)
WORLD_FIELDS = ["btuf_world", "simulator", "scene", "scene_sha256", "seed", "runs", "time", "blackboard", "state",
                "checksum", "mark", "extra"]
STATE_FIELDS = ["time", "steps", "facts", "bodies", "extra"]


@st.composite
def world_files(draw):
    """A null world file changed the way a person or an attacker could: fields replaced,
    added or removed (also inside its state), then the checksum and this machine's mark
    made again (or not), or the text cut short."""
    doc = {"btuf_world": 1, "simulator": "null", "scene": None, "scene_sha256": None, "seed": 0, "runs": 1,
           "time": 0.05, "blackboard": {}, "state": {"time": 0.05, "steps": 3, "facts": {"done": True}, "bodies": {}}}
    for _ in range(draw(st.integers(0, 3))):
        field = draw(st.sampled_from(WORLD_FIELDS + ["state." + f for f in STATE_FIELDS]))
        where, key = (doc["state"], field[6:]) if field.startswith("state.") and isinstance(doc.get("state"), dict) \
            else (doc, field)
        if draw(st.booleans()):
            where[key] = draw(JSON_VALUES)
        else:
            where.pop(key, None)
    from btuf_cli.running import world as worlds, world_key

    if draw(st.booleans()):
        try:
            body = worlds._body(doc)
        except (TypeError, ValueError):
            body = None
        if body is not None:
            doc["checksum"] = worlds.hashlib.sha256(body).hexdigest()
            doc["mark"] = world_key.mark(body)
    text = json.dumps(doc, sort_keys=True)
    return text[:draw(st.integers(0, len(text)))] if draw(st.integers(0, 9)) == 0 else text


@given(text=world_files())
def test_any_world_file_is_used_or_refused_in_one_line(built, tmp_path_factory, text):
    folder = tmp_path_factory.mktemp("fuzz-world")
    shutil.copytree(built, folder, dirs_exist_ok=True)
    world = folder / "w.json"
    world.write_text(text)
    for argv in (["world", "show", world], ["run", folder / "t.toml", "--world", world, "--max-ticks", "20"]):
        before = files(folder)
        code, out, err = run_btuf(*argv)
        check(code, out, err)
        assert code in ((0, 2) if argv[0] == "world" else (0, 1, 2)), (argv, code, err)  # 1: the tree failed
        if code == 2:
            assert files(folder) == before, argv


# --- a stateful editor --------------------------------------------------------------


class Editing(RuleBasedStateMachine):
    """A person and their scripts adapting one tree. The model: for every change in effect
    the text it found and the text it left (undo gives back the first, and refuses
    without --force unless the file is the second); the same for every undo that redo
    can take back; and the text btuf last wrote (the file, unless edited by hand since)."""

    def __init__(self):
        super().__init__()
        self.folder = Path(tempfile.mkdtemp(prefix="btuf-fuzz-"))
        self.tree = self.folder / "t.toml"
        code, _, err = run_btuf("new", self.tree)
        assert code == 0, err
        self.undos: list[tuple[str, str]] = []  # (before, after) of each change undo takes back, the next last
        self.redos: list[tuple[str, str]] = []  # (before, after) of each undo redo takes back, the next last
        self.written = self.tree.read_text()
        self.phantom = False

    @property
    def hand_edited(self) -> bool:
        return self.tree.read_text() != self.written

    def teardown(self):
        shutil.rmtree(self.folder, ignore_errors=True)

    def _settled(self) -> dict:
        """The files as any command that locks the tree leaves them before its own work."""
        transaction.settle(self.tree)
        return files(self.folder)

    def _edit(self, *argv):
        self.phantom = False
        before = self._settled()
        text_before = self.tree.read_text()
        code, out, err = run_btuf(*argv)
        check(code, out, err)
        if code == 0:
            self.written = self.tree.read_text()
            self.undos.append((text_before, self.written))
            self.redos.clear()
            if argv[0] in ("move", "set", "replace"):
                assert out == "", (argv, out)
        elif code == 2:
            assert files(self.folder) == before, (argv, err)

    def _step(self, op: str, force: bool):
        """undo or redo: byte-exact, refused only when there is nothing to take back or
        the file is not what that change left (without --force)."""
        self.phantom = False
        before = self._settled()
        current = self.tree.read_text()
        done, other = (self.undos, self.redos) if op == "undo" else (self.redos, self.undos)
        code, out, err = run_btuf(op, self.tree, *(["--force"] if force else []))
        check(code, out, err)
        if code == 2:
            assert files(self.folder) == before, err
            if done and (force or current == done[-1][1]):
                pytest.fail(f"{op} refused although {len(done)} changes can be taken back: {err}")
            return
        assert code == 0 and out == ""
        assert done and (force or current == done[-1][1]), err
        text, _ = done.pop()
        self.written = self.tree.read_text()
        assert self.written == text, f"{op} is not byte-exact"
        other.append((current, self.written))

    @rule(skill=st.sampled_from(SKILLS), at=st.one_of(st.none(), st.integers(-1, 4)))
    def add_action(self, skill, at):
        self._edit("add-action", self.tree, skill, *([] if at is None else ["--at", at]))

    @rule(condition=st.sampled_from(CONDITIONS))
    def add_condition(self, condition):
        self._edit("add-condition", self.tree, condition)

    @rule(action=st.sampled_from(SKILLS[:3]), at=st.integers(0, 2))
    def chain(self, action, at):
        self._edit("chain", self.tree, "--condition", "FactHolds", "--action", action, "--at", at)

    @rule(kind=st.sampled_from(["sequence", "fallback", "retry", "inverter"]))
    def add_node(self, kind):
        extra = ["--count", "2"] if kind == "retry" else []
        self._edit("add-node", self.tree, kind, *extra)

    @rule(node=st.sampled_from(["a1", "a2", "a3", "c1", "c2", "bc1", "sq1", "d1", "S1", "R0", "Wait", "nothing"]))
    def remove(self, node):
        self._edit("remove", self.tree, node)

    @rule(node=st.sampled_from(["a1", "a2", "a3", "c1", "c2", "bc1", "sq1", "d1", "S1", "I0", "Wait"]),
          at=st.one_of(st.none(), st.integers(-1, 3)),
          into=st.one_of(st.none(), st.sampled_from(["S1", "F0", "R0", "bc1", "bs1", "sq1", "fb1", "d1", "a1"])))
    def move(self, node, at, into):
        self._edit("move", self.tree, node, *([] if at is None else ["--at", at]),
                   *([] if into is None else ["--in", into]))

    @rule(node=st.sampled_from(["a1", "a2", "a3", "c1", "bc1", "sq1", "fb1", "d1", "S1", "tree", "nothing"]),
          words=st.lists(st.sampled_from(["ticks=2", "ticks=0", "result=FAILURE", "fact=x", "value=false",
                                          "name=again", "--unset=ticks", "--unset=fact", "--unset=label",
                                          "--label=L", "--memory", "--reactive", "--count=3", "count=0", "ticks=x"]),
                         min_size=1, max_size=3, unique=True))
    def set(self, node, words):
        self._edit("set", self.tree, node, *[w for word in words for w in (word.split("=", 1) if word[:2] == "--" else [word])])

    @rule(node=st.sampled_from(["a1", "a2", "a3", "c1", "c2", "bc1", "I0", "Wait"]),
          skill=st.sampled_from(["Wait", "SetFact", "FactHolds", "NoSuch"]))
    def replace(self, node, skill):
        self._edit("replace", self.tree, node, skill)

    @rule(force=st.booleans())
    def undo(self, force):
        self._step("undo", force)

    @rule(force=st.booleans())
    def redo(self, force):
        self._step("redo", force)

    @precondition(lambda self: not self.phantom)
    @rule(extra=st.sampled_from(["# a comment\n", "\n"]))
    def hand_edit(self, extra):
        """A valid change made in an editor: undo must then refuse without --force."""
        self.tree.write_text(self.tree.read_text() + extra)

    @rule(garbage=st.sampled_from(["not toml [[[", "format = 99\n", "", "\x00\x01"]))
    def hand_damage_and_repair(self, garbage):
        """A broken file: every edit is refused, byte-identical; then the person puts it back."""
        good = self.tree.read_text()
        self.tree.write_text(garbage)
        before = self._settled()
        for argv in (["add-action", self.tree, "Wait"], ["undo", self.tree], ["redo", self.tree],
                     ["move", self.tree, "a1", "--at", "0"], ["set", self.tree, "a1", "ticks=1"], ["show", self.tree]):
            code, out, err = run_btuf(*argv)
            check(code, out, err)
            assert code == 2 and files(self.folder) == before
        self.tree.write_text(good)

    @rule(cut=st.integers(1, 40))
    def torn_history(self, cut):
        """A writer killed in the middle of its history line (the tree was not replaced)."""
        log = history.path_for(self.tree)
        transaction.settle(self.tree)
        entry = json.dumps({"op": "edit", "command": "btuf add-action t.toml Wait", "before": "x" * 30})
        with open(log, "a", encoding="utf-8") as handle:
            handle.write(entry[:cut])

    @rule()
    def unlanded_edit(self):
        """A writer killed after its history line, before the rename."""
        from btuf_cli.document.cache import fingerprint

        current = self.tree.read_text()
        entry = history.edit_entry("btuf add-action t.toml Ghost", ["a99"], current, current + "# never\n")
        entry.update(prior=fingerprint(current), after=fingerprint(current + "# never\n"))
        if not self.hand_edited:
            transaction.settle(self.tree)  # a writer settles what an earlier one left, then dies
            history.append(self.tree, entry)
            self.phantom = True  # until the next btuf command settles it

    @precondition(lambda self: not self.hand_edited)
    @rule(count=st.integers(2, 4))
    def racing_editors(self, count):
        self.phantom = False
        """Several editors at once, each in its own process: none of their edits is lost."""
        pids = []
        for index in range(count):
            pid = os.fork()
            if pid == 0:
                code = 3
                try:
                    null = os.open(os.devnull, os.O_WRONLY)
                    os.dup2(null, 1)
                    os.dup2(null, 2)
                    code = cli.run(["add-action", str(self.tree), "SetFact", "--param", f"ticks={index + 1}"])
                finally:
                    os._exit(code)
            pids.append(pid)
        codes = [os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) for pid in pids]
        assert codes == [0] * count
        text = self.tree.read_text()
        for index in range(count):
            assert f"ticks = {index + 1}\n" in text
        # Which editor won which turn is the scheduler's choice: take the versions they
        # made from the history, and check that each is one step of the undo stack.
        items = history.entries(self.tree)
        stack, redo = history.stacks(items)
        assert len(stack) == len(self.undos) + count and not redo
        found = [items[i]["before"] for i in stack[-count:]]
        self.undos += list(zip(found, found[1:] + [text]))
        self.redos.clear()
        self.written = text

    @invariant()
    def tree_and_history_agree(self):
        from btuf_cli.document.cache import fingerprint

        if self.hand_edited:
            return
        changes = [e for e in history.entries(self.tree) if e.get("op") in history.CHANGES]
        assert changes and changes[-1]["after"] == fingerprint(self.tree.read_text())
        store.load(self.tree)


TestEditing = Editing.TestCase


# --- files btuf reads back: results files, demonstrations, traces ------------------------

#: JSON texts that have tripped readers: numbers no float holds, NaN, nesting Python's
#: recursion cannot follow, values of every other type.
NASTY_JSON = st.sampled_from([
    "0", "1", "-1", "2", "3", "1.5", "-0.0", "true", "false", "null", '""', '"x"', '"SUCCESS"', '"a1"', "[]", "{}",
    "[0]", "[0.1, 0.2, 0.3]", "[0, 0, 0, 1]", "NaN", "Infinity", "-Infinity", "1e999", "-1e999", "9" * 5000,
    "-" + "9" * 5000, "[" * 100000 + "]" * 100000, '{"a":' * 5000 + "1" + "}" * 5000, '"\\u001b[31m"',
])
_HOLE = "\x00hole\x00"


def _with(item: dict, key, raw: str, index=None) -> str:
    """``item`` as a JSON line with ``key``'s value (or its element ``index``) the raw JSON text ``raw``."""
    item = json.loads(json.dumps(item))
    if index is None:
        item[key] = _HOLE
    else:
        item[key][index] = _HOLE
    return json.dumps(item).replace(json.dumps(_HOLE), raw)


@st.composite
def damaged_lines(draw, lines: list[str]) -> str:
    """A JSON Lines file's text made from ``lines`` (JSON objects, the first a header) by a
    few edits of the kinds a person, a crash or an attacker makes; maybe with a torn end."""
    lines = list(lines)
    for _ in range(draw(st.integers(0, 3))):
        at = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["set", "item", "drop", "add", "raw", "copy", "remove"]))
        item = strictly_json(lines[at])
        if op in ("set", "item", "drop", "add") and isinstance(item, dict) and item:
            key = draw(st.sampled_from(sorted(item)))
            if op == "set":
                lines[at] = _with(item, key, draw(NASTY_JSON))
            elif op == "item" and isinstance(item[key], list) and item[key]:
                lines[at] = _with(item, key, draw(NASTY_JSON), draw(st.integers(0, len(item[key]) - 1)))
            elif op == "drop":
                lines[at] = json.dumps({k: v for k, v in item.items() if k != key})
            elif op == "add":
                lines[at] = _with({**item, "extra": 0}, "extra", draw(NASTY_JSON))
        elif op == "raw":
            lines[at] = draw(st.sampled_from(["", "not json", "[]", "{}", "\x00", "{\"tree\": 0", "\ufeff{}"]) | st.text(max_size=8))
        elif op == "copy":
            lines.insert(draw(st.integers(0, len(lines))), lines[at])
        elif op == "remove" and len(lines) > 1:
            del lines[at]
    text = "".join(line.replace("\n", " ") + "\n" for line in lines)
    if draw(st.booleans()):  # a crash in the middle of a last line
        text += draw(st.sampled_from(lines))[:draw(st.integers(1, 30))].replace("\n", " ")
    return text


def strictly_json(line: str):
    """The line as standard JSON, or None where it is none (NaN, 1e999, 5000 digits, too deep)."""
    def refuse(_text):
        raise ValueError

    def finite(text):
        value = float(text)
        if value != value or value in (float("inf"), float("-inf")):
            raise ValueError
        return value

    try:
        return json.loads(line, parse_constant=refuse, parse_float=finite)
    except (ValueError, RecursionError):
        return None


def damaged_copy(data, built: Path, name: str, tmp_path_factory) -> tuple[Path, list[str], str]:
    """A copy of the folder ``built`` whose file ``name`` is damaged: (the copy, the file's
    lines as built, its damaged text)."""
    folder = tmp_path_factory.mktemp("fuzz-damaged")
    shutil.copytree(built, folder, dirs_exist_ok=True)
    good = (built / name).read_text().splitlines()
    text = data.draw(damaged_lines(good))
    (folder / name).write_text(text, encoding="utf-8", errors="surrogatepass")
    return folder, good, text


def holds_no_json_object(text: str) -> bool:
    """Whether a line of ``text`` (blank ones aside) is no standard JSON object."""
    return any(line.strip() and not isinstance(strictly_json(line), dict) for line in text.split("\n"))


def in_folder(folder: Path, *argv) -> tuple[int, str, str]:
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        return run_btuf(*argv)
    finally:
        os.chdir(cwd)


def refused_alone(code: int, out: str, err: str, before: dict, folder: Path) -> None:
    """What every refusal owes: exit 2, one line, every file as it was."""
    check(code, out, err)
    assert code in (0, 2), (code, err)
    if code == 2:
        assert files(folder) == before, err


SWEEP = ["sweep", "w.toml", "v.toml", "--simulator", "null", "--episodes", "2", "-o", "r.json", "--max-ticks", "50"]


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """A finished sweep of two trees over 2 episodes in the null world."""
    folder = tmp_path_factory.mktemp("fuzz-sweep")
    for argv in (["new", "w.toml"], ["add-action", "w.toml", "Wait"], ["new", "v.toml"],
                 ["add-action", "v.toml", "Wait", "-p", "ticks=3"], SWEEP):
        code, _, err = in_folder(folder, *argv)
        assert code == 0, err
    return folder


@given(data=st.data())
def test_resume_counts_only_what_the_results_file_supports(swept, tmp_path_factory, data):
    folder, good, text = damaged_copy(data, swept, "r.results.jsonl", tmp_path_factory)
    before = files(folder)
    code, out, err = in_folder(folder, *SWEEP, "--resume")
    refused_alone(code, out, err, before, folder)
    lines = text.split("\n")[:-1]  # the torn end aside
    known = {json.dumps(json.loads(line), sort_keys=True) for line in good[1:]}
    own = [json.dumps(strictly_json(line), sort_keys=True) if strictly_json(line) is not None else None
           for line in lines[1:]]
    if lines and lines[0] == good[0] and all(line in known for line in own) and len(set(own)) == len(own):
        assert code == 0, err  # nothing but the sweep's own lines, each once: never refused
    if any(not isinstance(strictly_json(line), dict) for line in lines):
        assert code == 2, err  # a line that is no standard JSON object (a blank one too) is never trusted
    if code == 0:
        report = json.loads((folder / "r.json").read_text())
        assert report["finished_episodes"] == report["planned_episodes"] == 4 and report["complete"]
        assert [s["episodes"] for s in report["summary"]] == [2, 2]
        if "resuming:" in err:
            done = int(err.split("resuming: ")[1].split(" ")[0])
            assert done <= min(4, len(lines) - 1)


@pytest.fixture(scope="module")
def demonstrated(tmp_path_factory):
    """A demonstration of 12 samples."""
    from test_learning import demo_text, reach_samples

    folder = tmp_path_factory.mktemp("fuzz-demo")
    (folder / "d.jsonl").write_text(demo_text(reach_samples(12)))
    return folder


@given(data=st.data())
def test_a_demonstration_is_taught_or_refused_in_one_line(demonstrated, tmp_path_factory, data):
    folder, _, text = damaged_copy(data, demonstrated, "d.jsonl", tmp_path_factory)
    before = files(folder)
    code, out, err = in_folder(folder, "teach", "Reach", "d.jsonl", "-o", "Reach.toml")
    refused_alone(code, out, err, before, folder)
    if holds_no_json_object(text):
        assert code == 2, err
    if code == 0:
        assert skill_is_finite(folder / "Reach.toml")


def skill_is_finite(path: Path) -> bool:
    import math
    import tomllib

    doc = tomllib.loads(path.read_text())
    numbers = doc["primitive"]["start"] + doc["primitive"]["goal"] + doc["primitive"]["weights"]
    return all(math.isfinite(v) for v in numbers)


@pytest.fixture(scope="module")
def traced(tmp_path_factory):
    """A tree and the trace of two episodes of it in the null world."""
    folder = tmp_path_factory.mktemp("fuzz-trace")
    for argv in (["new", "t.toml"], ["add-condition", "t.toml", "FactHolds"], ["add-action", "t.toml", "Wait"],
                 ["run", "t.toml", "--simulator", "null", "--episodes", "2", "--trace", "t.jsonl"]):
        code, _, err = in_folder(folder, *argv)
        assert code in (0, 1), err
    return folder


@given(data=st.data(), command=st.sampled_from([["render", "t.toml", "--trace", "t.jsonl", "-o", "x.dot"],
                                                ["render", "t.toml", "--trace", "t.jsonl", "--tick", "2", "-o", "x.dot"],
                                                ["export", "t.toml", "--trace", "t.jsonl", "-o", "x.btlog"]]))
def test_a_trace_is_drawn_or_refused_in_one_line(traced, tmp_path_factory, data, command):
    folder, _, text = damaged_copy(data, traced, "t.jsonl", tmp_path_factory)
    before = files(folder)
    code, out, err = in_folder(folder, *command)
    refused_alone(code, out, err, before, folder)
    if holds_no_json_object(text):
        assert code == 2, err
