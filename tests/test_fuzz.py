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
    st.tuples(st.sampled_from(["remove", "undo", "show", "log", "stats", "render"]),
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


# --- a stateful editor --------------------------------------------------------------


class Editing(RuleBasedStateMachine):
    """A person and their scripts adapting one tree: the model is the list of versions
    undo must walk back through, and whether someone edited the file by hand."""

    def __init__(self):
        super().__init__()
        self.folder = Path(tempfile.mkdtemp(prefix="btuf-fuzz-"))
        self.tree = self.folder / "t.toml"
        code, _, err = run_btuf("new", self.tree)
        assert code == 0, err
        self.versions = [self.tree.read_text()]  # the versions undo will restore, oldest first
        self.hand_edited = False
        self.dirty: list[bool] = []  # per edit in effect: whether the file it changed had been hand-edited
        self.phantom = False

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
            self.versions.append(self.tree.read_text())
            assert self.versions[-2] == text_before or self.hand_edited
            self.dirty.append(self.hand_edited)  # undo back to here meets that hand edit again
            self.hand_edited = False
            self.versions[-2] = text_before  # what undo restores is what the file was
        elif code == 2:
            assert files(self.folder) == before, (argv, err)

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

    @rule(force=st.booleans())
    def undo(self, force):
        self.phantom = False
        before = self._settled()
        current = self.tree.read_text()
        code, out, err = run_btuf("undo", self.tree, *(["--force"] if force else []))
        check(code, out, err)
        if code == 2:
            assert files(self.folder) == before, err
            if len(self.versions) > 1 and not self.hand_edited:
                pytest.fail(f"undo refused although {len(self.versions) - 1} edits are in effect: {err}")
            return
        assert code == 0
        assert len(self.versions) > 1 and (force or not self.hand_edited), err
        self.versions.pop()
        assert self.tree.read_text() == self.versions[-1], "undo is not byte-exact"
        self.hand_edited = self.dirty.pop()
        del current

    @precondition(lambda self: not self.phantom)
    @rule(extra=st.sampled_from(["# a comment\n", "\n"]))
    def hand_edit(self, extra):
        """A valid change made in an editor: undo must then refuse without --force."""
        self.tree.write_text(self.tree.read_text() + extra)
        self.hand_edited = True

    @rule(garbage=st.sampled_from(["not toml [[[", "format = 99\n", "", "\x00\x01"]))
    def hand_damage_and_repair(self, garbage):
        """A broken file: every edit is refused, byte-identical; then the person puts it back."""
        good = self.tree.read_text()
        self.tree.write_text(garbage)
        before = self._settled()
        for argv in (["add-action", self.tree, "Wait"], ["undo", self.tree], ["show", self.tree]):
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
        stack = history.undo_stack(items)
        assert len(stack) == len(self.versions) - 1 + count
        self.versions = self.versions[:len(self.versions) - 1] + [items[i]["before"] for i in stack[-count:]] + [text]
        self.dirty += [False] * count

    @invariant()
    def tree_and_history_agree(self):
        from btuf_cli.document.cache import fingerprint

        if self.hand_edited:
            return
        changes = [e for e in history.entries(self.tree) if e.get("op") in history.CHANGES]
        assert changes and changes[-1]["after"] == fingerprint(self.tree.read_text())
        store.load(self.tree)


TestEditing = Editing.TestCase
