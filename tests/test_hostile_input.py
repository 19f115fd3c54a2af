"""Input made to hang btuf, fill its memory or waste its time: every such file or line is
refused quickly with one line and exit 2, naming btuf's limit."""

from __future__ import annotations

import os
import subprocess
import time

import pytest

from btuf_cli.document import store
from btuf_cli.errors import BtufError
from btuf_cli.interchange import btcpp_import
from btuf_cli.learning import keys
from btuf_testing import btuf_executable, run_btuf


def _one_line_error(code: int, err: str, code_wanted: int = 2) -> str:
    assert code == code_wanted, err
    assert err.startswith("btuf: error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


# --- only plain files are read, and only so much of them -------------------------------


def test_a_fifo_a_device_and_an_oversized_file_are_refused_without_reading(tmp_path, monkeypatch):
    fifo = tmp_path / "pipe.xml"
    os.mkfifo(fifo)  # no writer: a blocking open would wait for ever
    for path in (fifo, "/dev/zero"):
        with pytest.raises(BtufError, match="is not a plain file"):
            store.read_input(path, "XML file")
    big = tmp_path / "big.toml"
    big.write_bytes(b"x" * 2000)
    monkeypatch.setattr(store, "MAX_FILE_BYTES", 1000)
    with pytest.raises(BtufError, match="larger than 0 MB .btuf's limit"):
        store.read_text(big)
    monkeypatch.setattr(store, "MAX_FILE_BYTES", 2000)
    assert store.read_text(big) == "x" * 2000


def test_reading_text_keeps_universal_newlines(tmp_path):
    path = tmp_path / "t.toml"
    path.write_bytes(b"a\r\nb\rc\n")
    assert store.read_text(path) == "a\nb\nc\n"


@pytest.mark.parametrize("args", [["import", "{x}", "-o", "t.toml"], ["show", "{x}"], ["demo", "show", "{x}", "-o", "p.png"],
                                  ["world", "show", "{x}"]])
def test_commands_refuse_a_fifo_or_dev_zero_instead_of_hanging(tmp_path, args):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for name in (fifo, "/dev/zero"):
        proc = subprocess.run([btuf_executable(), *(a.format(x=name) for a in args)], cwd=tmp_path,
                              capture_output=True, text=True, timeout=20)
        _one_line_error(proc.returncode, proc.stderr)
        assert "is not a plain file" in proc.stderr
    assert not (tmp_path / "t.toml").exists()


def test_a_fifo_among_the_learned_skills_is_skipped_not_waited_for(tmp_path, btuf):
    (tmp_path / "skills").mkdir()
    os.mkfifo(tmp_path / "skills" / "stuck.toml")
    btuf("new", "t.toml", check=0)
    for args in (["skills"], ["add-action", "t.toml", "Wait"]):
        proc = subprocess.run([btuf_executable(), *args], cwd=tmp_path, capture_output=True, text=True, timeout=20)
        assert proc.returncode == 0, proc.stderr
        assert "learned skill skipped" in proc.stderr and "is not a plain file" in proc.stderr


def test_a_fifo_planted_as_the_history_is_refused_and_the_tree_kept(tmp_path, btuf):
    btuf("new", "t.toml", check=0)
    before = (tmp_path / "t.toml").read_bytes()
    (tmp_path / ".t.toml.history").unlink()
    os.mkfifo(tmp_path / ".t.toml.history")
    for args in (["add-action", "t.toml", "Wait"], ["log", "t.toml"]):
        proc = subprocess.run([btuf_executable(), *args], cwd=tmp_path, capture_output=True, text=True, timeout=20)
        assert "is not a plain file" in _one_line_error(proc.returncode, proc.stderr)
    assert (tmp_path / "t.toml").read_bytes() == before


# --- BehaviorTree.CPP imports ----------------------------------------------------------------


def _subtree_bomb(levels: int) -> str:
    """Each tree calls the next twice: 2**levels leaves from a few kilobytes."""
    trees = [f'<BehaviorTree ID="T{i}"><Sequence><SubTree ID="T{i + 1}"/><SubTree ID="T{i + 1}"/></Sequence>'
             f"</BehaviorTree>" for i in range(levels)]
    return (f'<root BTCPP_format="4" main_tree_to_execute="T0">{"".join(trees)}'
            f'<BehaviorTree ID="T{levels}"><AlwaysSuccess/></BehaviorTree></root>')


def test_an_import_that_expands_past_the_node_limit_is_refused_quickly(tmp_path):
    path = tmp_path / "bomb.xml"
    path.write_text(_subtree_bomb(24))  # 2.4 KB, 33 million nodes
    started = time.monotonic()
    code, _, err = run_btuf("import", path, "-o", tmp_path / "t.toml")
    assert time.monotonic() - started < 20
    assert f"expands to more than {btcpp_import.MAX_NODES} nodes" in _one_line_error(code, err)
    assert not (tmp_path / "t.toml").exists()
    path.write_text(_subtree_bomb(4))  # a real file with SubTrees still imports
    code, _, err = run_btuf("import", path, "-o", tmp_path / "t.toml")
    assert code == 0, err


def test_a_file_of_too_many_elements_is_refused_while_it_is_parsed(tmp_path):
    path = tmp_path / "many.xml"
    path.write_text("<root>" + "<a/>" * (btcpp_import.MAX_NODES + 1) + "</root>")
    code, _, err = run_btuf("import", path, "-o", tmp_path / "t.toml")
    assert f"holds more than {btcpp_import.MAX_NODES} elements" in _one_line_error(code, err)


@pytest.mark.parametrize("opening", ["<!--", "<![CDATA["])
def test_unclosed_comments_take_linear_time_and_are_still_refused(tmp_path, opening):
    text = "<root>" + opening * (128 * 1024 // len(opening)) + "</root>"
    started = time.monotonic()
    btcpp_import.strict(text)  # was quadratic: about a minute for these 128 KB
    assert time.monotonic() - started < 2
    path = tmp_path / "c.xml"
    path.write_text(text)
    code, _, err = run_btuf("import", path, "-o", tmp_path / "t.toml")
    assert "not XML" in _one_line_error(code, err)


def test_closed_comments_are_still_dropped_with_their_lines_kept():
    assert btcpp_import.strict("<a><!-- x -- y\n --><b/></a>") == "<a>\n<b/></a>"


# --- key scripts ---------------------------------------------------------------------------------


def test_a_key_script_longer_than_the_limit_is_refused():
    for text in ("1e300 enter\n", "0 w 1e308\n5 enter\n", f"{keys.MAX_SECONDS + 1:g} enter\n"):
        with pytest.raises(BtufError, match=r"k line \d: ends after 3600 s \(btuf's limit"):
            keys.parse(text, "k")
    assert keys.parse(f"0 w 1\n{keys.MAX_SECONDS:g} enter\n", "k")[-1].key == "enter"


# --- session lines ----------------------------------------------------------------------------


def test_a_huge_session_line_is_refused_at_once_and_the_session_goes_on(tmp_path, btuf):
    btuf("new", "t.toml", check=0)
    lines = "add-action Wait --label " + "x" * 5_000_000 + "\nadd-action Wait\n"
    started = time.monotonic()
    proc = btuf("session", "t.toml", "--simulator", "null", input=lines)
    assert time.monotonic() - started < 20  # shlex on the 5 MB line: minutes
    assert "longer than 65536 characters (btuf's limit for a session line)" in proc.stderr
    assert proc.stdout.split() == ["a1"] and proc.returncode == 2


# --- a piped session and Ctrl-C -------------------------------------------------------------


def test_a_piped_session_exits_with_its_worst_line_status(tmp_path, btuf):
    btuf("new", "t.toml", check=0)
    ok = "add-action Wait\n"
    assert btuf("session", "t.toml", "--simulator", "null", input=ok).returncode == 0
    assert btuf("session", "t.toml", "--simulator", "null", input="frobnicate\n" + ok).returncode == 2
    failed_run = "add-action Wait -p result=FAILURE\nrun\n"
    assert btuf("session", "t.toml", "--simulator", "null", input=failed_run + ok).returncode == 1
    assert btuf("session", "t.toml", "--simulator", "null", input=failed_run + "remove nowhere\n").returncode == 2


def test_ctrl_c_ends_a_piped_session_with_130(tmp_path, btuf):
    import signal

    btuf("new", "t.toml", check=0)
    proc = subprocess.Popen([btuf_executable(), "session", "t.toml", "--simulator", "null"], cwd=tmp_path,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdin.write("add-action Wait\n")
    proc.stdin.flush()
    assert proc.stdout.readline() == "a1\n"  # the session is reading its next line
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError("the session went on after Ctrl-C") from None
    assert proc.returncode == 130 and err.strip().endswith("btuf: interrupted") and "Traceback" not in err


@pytest.mark.parametrize("stage", ["begin", "run", "cancel", "flush"])
def test_ctrl_c_at_any_stage_of_the_entry_point_is_exit_130(monkeypatch, capsys, stage):
    """Before, between or after the command itself, a KeyboardInterrupt that escaped would
    make Python end btuf by the signal (no exit 130, a traceback)."""
    import sys

    from btuf_cli import __main__ as entry
    from btuf_cli import cli
    from btuf_cli.pictures import ahead

    def interrupt(*_args, **_kwargs):
        raise KeyboardInterrupt

    def fake_exit(code):  # os._exit would end the test run itself
        raise SystemExit(code)

    monkeypatch.setattr(entry.os, "_exit", fake_exit)
    monkeypatch.setattr(sys, "argv", ["btuf", "--version"])
    monkeypatch.setattr(cli, "run", lambda: 0)
    target = {"begin": (ahead, "begin"), "run": (cli, "run"), "cancel": (ahead, "cancel"),
              "flush": (entry, "_exit")}[stage]
    if stage == "flush":  # the first exit is cut short by Ctrl-C, the second one ends btuf
        real = entry._exit
        calls = iter([interrupt, real])
        monkeypatch.setattr(entry, "_exit", lambda code: next(calls)(code))
    elif stage == "cancel":
        calls = iter([interrupt, lambda: None])
        monkeypatch.setattr(ahead, "cancel", lambda: next(calls)())
    else:
        monkeypatch.setattr(*target, interrupt)
    import signal

    monkeypatch.setattr(signal, "signal", lambda *args: None)  # the test's own Ctrl-C stays as it is
    with pytest.raises(SystemExit) as ended:
        entry.main()
    assert ended.value.code == 130
    assert capsys.readouterr().err == "btuf: interrupted\n"


@pytest.mark.slow  # 40 real commands: a few seconds
def test_sigint_at_varied_moments_of_an_edit_ends_in_130_or_success_and_a_consistent_tree(tmp_path, btuf):
    """Ctrl-C at 40 moments of `add-action`: btuf's answer is always exit 0 or 130, never
    death by the signal, and the tree and its history always agree. (A SIGINT that lands
    in the interpreter's own start-up, before btuf's first line runs, is Python's: it is
    recognised by a traceback with no frame of btuf_cli in it.)"""
    import signal

    btuf("new", "t.toml", check=0)
    started = time.monotonic()
    subprocess.run([btuf_executable(), "add-action", "t.toml", "Wait"], cwd=tmp_path, check=True, capture_output=True)
    took = time.monotonic() - started
    for attempt in range(40):
        proc = subprocess.Popen([btuf_executable(), "add-action", "t.toml", "Wait"], cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(took * attempt / 40)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
        in_btuf = "btuf_cli" + os.sep in err or not err.strip() and proc.returncode >= 0
        if in_btuf or proc.returncode not in (-signal.SIGINT, 1):
            assert proc.returncode in (0, 130), (attempt, proc.returncode, err)
            assert "Traceback" not in err, err
    assert btuf("undo", "t.toml").returncode == 0  # the history and the tree agree
    store.load(tmp_path / "t.toml")


# --- what files say reaches the terminal escaped ---------------------------------------------

#: An ESC sequence that retitles a terminal, rich markup, a bidi override and a C1 CSI.
NASTY = "\x1b]0;owned\x07[red]x[/]\u202egnp\x9b31m"


def _no_raw_control(*outputs: str) -> None:
    from btuf_cli.text import UNSAFE_RE

    for text in outputs:
        found = UNSAFE_RE.findall(text.replace("\n", "").replace("\t", ""))
        assert not found, (found, text)


def test_printable_markup_and_json_text_show_every_unsafe_character_as_an_escape():
    import json

    from btuf_cli.text import json_text, markup, printable

    assert printable(NASTY) == "\\x1b]0;owned\\x07[red]x[/]\\u202egnp\\x9b31m"
    assert markup("[red]x[/]") == "\\[red]x\\[/]"
    text = json_text({NASTY: NASTY}, ensure_ascii=False)
    _no_raw_control(text)
    assert json.loads(text) == {NASTY: NASTY}


def _crafted_world(btuf, tmp_path):
    from btuf_cli.running import world as worlds

    btuf("world", "new", "w.json", "--simulator", "null", check=0)
    doc = worlds.decode((tmp_path / "w.json").read_text(), "w")
    doc["state"]["facts"] = {NASTY: True}
    doc["blackboard"] = {NASTY: NASTY}
    (tmp_path / "w.json").write_text(worlds.encode(doc))


def test_world_show_and_set_escape_what_the_world_file_and_the_settings_say(tmp_path, btuf):
    import json

    _crafted_world(btuf, tmp_path)
    shown = btuf("world", "show", "w.json", check=0)
    _no_raw_control(shown.stdout, shown.stderr)
    assert "\\x1b]0;owned" in shown.stdout
    as_json = btuf("world", "show", "w.json", "--json", check=0)
    _no_raw_control(as_json.stdout)
    assert json.loads(as_json.stdout)["blackboard"] == {NASTY: NASTY}
    changed = btuf("world", "set", "w.json", f"fact.{NASTY}=false", check=0)
    _no_raw_control(changed.stdout, changed.stderr)
    assert "changed w.json: fact.\\x1b]0;owned" in changed.stderr


def test_show_log_and_errors_escape_labels_names_and_file_names(tmp_path, btuf):
    label = "[red]x[/]\u202egnp"  # control characters are refused in a tree; these are not
    btuf("new", "t.toml", "--name", label, check=0)
    btuf("add-node", "t.toml", "sequence", "--label", label, check=0)
    for args in (["show", "t.toml"], ["show", "t.toml", "--json"], ["log", "t.toml"]):
        proc = btuf(*args, check=0)
        _no_raw_control(proc.stdout, proc.stderr)
    assert "[red]x[/]\\u202egnp" in btuf("show", "t.toml").stdout  # markup printed as it is written
    for args in (["show", NASTY], ["import", NASTY + ".xml", "-o", "i.toml"], ["demo", "show", NASTY, "-o", "p.png"]):
        proc = btuf(*args, check=2)
        _no_raw_control(proc.stdout, proc.stderr)


def test_skills_escapes_a_learned_skill_description_and_file_name(tmp_path, btuf):
    from btuf_cli.learning import skillfile
    from test_learning import _fit

    (tmp_path / "skills").mkdir()
    (tmp_path / "skills" / "Reach.toml").write_text(skillfile.dumps(dict(_fit(), description=NASTY)))
    (tmp_path / "skills" / "\x1b]0;owned\x07\u202e.toml").write_text("not toml [")  # a file name is no path
    proc = btuf("skills", check=0)
    _no_raw_control(proc.stdout, proc.stderr)
    assert "[red]x[/]" in proc.stdout and "learned skill skipped" in proc.stderr


def test_check_escapes_the_tree_file_name_in_its_findings_and_summary(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    name = NASTY.replace("/", "") + ".toml"  # a file name, not a path
    run_btuf("new", "t.toml")
    os.rename("t.toml", name)
    code, out, err = run_btuf("check", name, "--simulator", "null")
    assert code == 1, err  # an empty action list is an error
    _no_raw_control(out, err)
    assert "fix: btuf add-action '\\x1b]0;owned" in err and "\n\\x1b]0;owned" in err  # a finding, the summary


def test_run_json_shows_the_tree_file_name_escaped_and_still_the_same_json(tmp_path, monkeypatch):
    import json

    monkeypatch.chdir(tmp_path)
    name = NASTY.replace("/", "") + ".toml"
    run_btuf("new", "t.toml")
    run_btuf("add-action", "t.toml", "Wait")
    os.rename("t.toml", name)
    code, out, err = run_btuf("run", name, "--simulator", "null", "--json")
    assert code == 0, err
    _no_raw_control(out, err)
    assert json.loads(out)["tree"] == name


def test_a_sweep_draws_a_tree_name_with_dollars_as_text(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run_btuf("new", "t.toml")
    run_btuf("add-action", "t.toml", "Wait")
    os.rename("t.toml", "a$\\frac{$.toml")  # malformed mathtext, were it parsed
    code, _, err = run_btuf("sweep", "a$\\frac{$.toml", "--simulator", "null", "--episodes", "1", "-o", "r.json")
    assert code == 0, err
    assert (tmp_path / "r.png").read_bytes().startswith(b"\x89PNG")


# --- pictures of huge labels, and on a full disk -----------------------------------------------


def _tree_with_label(path, label: str) -> None:
    import dataclasses

    run_btuf("new", path)
    tree = store.load(path)
    root = dataclasses.replace(tree.nodes[tree.root], label=label)
    path.write_text(store.dumps(dataclasses.replace(tree, nodes={**tree.nodes, tree.root: root})))


def test_a_megabyte_label_is_drawn_shortened(tmp_path):
    from btuf_cli.pictures import render

    tree = tmp_path / "t.toml"
    _tree_with_label(tree, "x" * 1_000_000)  # dot refuses a label over 16384 bytes: was exit 3
    code, _, err = run_btuf("render", tree, "-o", tmp_path / "t.svg")
    assert code == 0, err
    svg = (tmp_path / "t.svg").read_text()
    assert "x" * (render.MAX_SHOWN - 1) + "…" in svg and "x" * render.MAX_SHOWN not in svg


@pytest.fixture
def full_disk(tmp_path):
    """A folder on a 16 KiB tmpfs, filled (only root may mount one)."""
    folder = tmp_path / "full"
    folder.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16k", "tmpfs", str(folder)],
                                           capture_output=True).returncode != 0:
        pytest.skip("mounting a small tmpfs needs root")
    try:
        with open(folder / "fill", "wb") as handle, pytest.raises(OSError):
            handle.write(b"x" * 100_000)
            handle.flush()
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


@pytest.mark.parametrize("suffix", ["svg", "png", "dot"])
def test_rendering_onto_a_full_disk_is_one_line_and_exit_2(tmp_path, full_disk, suffix):
    tree = tmp_path / "t.toml"
    run_btuf("new", tree)
    code, _, err = run_btuf("render", tree, "-o", full_disk / f"p.{suffix}")
    assert f"full: cannot write p.{suffix}: No space left on device" in _one_line_error(code, err)
    assert sorted(p.name for p in full_disk.iterdir()) == ["fill"]


def test_ctrl_c_that_python_wraps_in_another_error_is_still_an_interruption(tmp_path, monkeypatch):
    # Ctrl-C during a class's creation reaches btuf as RuntimeError("Error calling
    # __set_name__ …") caused by the KeyboardInterrupt: exit 130, not an internal error.
    from btuf_cli.commands import edit as edit_commands
    from btuf_testing import run_btuf

    def wrapped(*args, **kwargs):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise RuntimeError("Error calling __set_name__ on 'Field' instance") from exc

    monkeypatch.chdir(tmp_path)
    assert run_btuf("new", "t.toml")[0] == 0
    monkeypatch.setattr(edit_commands, "checked_leaf", wrapped)
    code, _out, err = run_btuf("add-action", "t.toml", "Wait")
    assert code == 130 and "btuf: interrupted" in err and "internal error" not in err
