"""The installed ``btuf`` in real processes: scripts, parallel edits, killed writers, rebuilds."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import textwrap
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from btuf_cli.document import edits, store
from btuf_testing import btuf_executable, modules_loaded

SCRIPT = """
set -e
btuf new pick.toml --name pick-and-place
btuf add-condition pick.toml 'FactHolds?' --param fact=placed
a1=$(btuf add-action pick.toml SetFact --param fact=free)
btuf add-action pick.toml Wait
btuf add-action pick.toml Wait --param ticks=2
btuf add-action pick.toml SetFact --param fact=placed --at 2
bc=$(btuf chain pick.toml --at 1 --condition FactHolds --action SetFact | head -1)
btuf chain pick.toml --replace a3 --condition FactHolds --action Wait
btuf remove pick.toml "$bc"
btuf new further.toml
btuf add-action further.toml Wait --param ticks=5
btuf attach pick.toml further.toml --name place-further
btuf add-action pick.toml Wait --in p1
echo "a1=$a1 bc=$bc"
"""


def run_script(folder, script=SCRIPT):
    env = dict(os.environ, PATH=f"{os.path.dirname(btuf_executable())}:{os.environ['PATH']}")
    return subprocess.run(["bash", "-c", textwrap.dedent(script)], cwd=folder, env=env, capture_output=True, text=True)


@pytest.fixture(scope="module")
def scripted(tmp_path_factory):
    """The folder SCRIPT built, and what it printed: run once, read by the tests below."""
    folder = tmp_path_factory.mktemp("script")
    proc = run_script(folder)
    assert proc.returncode == 0, proc.stderr
    return folder, proc.stdout


def test_script_of_edits_builds_the_tree(scripted, tmp_path, btuf):
    built, stdout = scripted
    shutil.copytree(built, tmp_path, dirs_exist_ok=True)  # the undo below changes the copy only
    assert stdout.strip().splitlines()[-1] == "a1=a1 bc=bc1"
    data = json.loads(btuf("show", "pick.toml", "--json", check=0).stdout)
    top = [c["id"] for c in data["root"]["children"]]
    assert top == ["S0", "p1", "I0"]
    s1 = data["root"]["children"][0]["children"][0]["children"][-1]
    assert [c["id"] for c in s1["children"]] == ["a1", "a2", "a4", "bc2"]
    assert btuf("undo", "pick.toml").returncode == 0
    assert len(btuf("log", "pick.toml").stdout.splitlines()) == 12


def test_the_scripts_trees_are_rebuilt_from_their_logs(scripted, tmp_path):
    """`btuf log` lines, pasted into a fresh folder, build the same bytes (README: History)."""
    from btuf_testing import replay_log

    built, _ = scripted
    for name in ("further.toml", "pick.toml"):
        fresh = tmp_path / f"fresh-{name}"
        fresh.mkdir()
        assert replay_log(built / name, fresh, sources=built).read_bytes() == (built / name).read_bytes(), name


def test_same_commands_give_byte_identical_files(scripted, tmp_path):
    built, _ = scripted
    assert run_script(tmp_path).returncode == 0
    assert (tmp_path / "pick.toml").read_bytes() == (built / "pick.toml").read_bytes()


def test_parallel_edits_lose_nothing(tmp_path, btuf):
    btuf("new", "t.toml", check=0)
    n = 16
    with ThreadPoolExecutor(8) as pool:
        procs = list(pool.map(lambda i: btuf("add-action", "t.toml", "Wait", "--param", f"ticks={i}"), range(n)))
    assert all(p.returncode == 0 for p in procs), [p.stderr for p in procs]
    ids = sorted(p.stdout.strip() for p in procs)
    assert ids == sorted(f"a{i}" for i in range(1, n + 1))
    tree = store.load(tmp_path / "t.toml")
    assert sorted(tree.nodes["S1"].children) == ids
    assert sorted(tree.nodes[i].params["ticks"] for i in ids) == list(range(n))
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_killed_writer_leaves_old_or_new_file_and_no_stale_lock(tmp_path, btuf):
    tree = edits.new_guided("big")
    for i in range(4000):
        tree, _ = edits.add_leaf(tree, "action", "Wait")
    path = tmp_path / "big.toml"
    text = store.dumps(tree)
    path.write_text(text)
    valid = {text}
    for delay in (0.05, 0.15, 0.3, 0.45):
        proc = subprocess.Popen([btuf_executable(), "add-action", str(path), "Wait"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        current = path.read_text()
        store.loads(current)  # never a broken file
        valid.add(current)
    # The next command just works: no stale lock, no clean-up.
    done = btuf("add-action", "big.toml", "Wait", check=0)
    assert done.stdout.strip().startswith("a")
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*.tmp"))  # killed writers' leftovers gone
    assert btuf("undo", "big.toml").returncode == 0, btuf("log", "big.toml").stdout


def _holds(pid: int, name: str) -> bool:
    """Whether process ``pid`` has a file called ``name`` open."""
    try:
        return any(os.readlink(f"/proc/{pid}/fd/{fd}").endswith(name) for fd in os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return False


def test_interrupted_writer_sigint(tmp_path, btuf):
    btuf("new", "t.toml", check=0)
    proc = subprocess.Popen([btuf_executable(), "add-action", "t.toml", "Wait"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    # Ctrl-C once btuf is running (a SIGINT that lands in the interpreter's own start-up,
    # before any of btuf's code, is Python's to report): when it holds the tree's lock.
    deadline = time.monotonic() + 10
    while proc.poll() is None and time.monotonic() < deadline and not _holds(proc.pid, ".t.toml.lock"):
        time.sleep(0.001)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate()
    assert b"Traceback" not in err
    assert proc.returncode in (0, 130)
    store.load(tmp_path / "t.toml")
    btuf("add-action", "t.toml", "Wait", check=0)


def test_unwritable_folder_is_exit_2(tmp_path, btuf):
    path = tmp_path / "t.toml"
    btuf("new", path, check=0)
    before = path.read_bytes()
    # Root ignores permission bits, so make the folder's sidecar paths impossible instead:
    # a directory where the lock file must go.
    (tmp_path / ".t.toml.lock").unlink()
    (tmp_path / ".t.toml.lock").mkdir()
    result = btuf("add-action", path, "Wait")
    assert result.returncode == 2 and result.stderr.startswith("btuf: error:") and "Traceback" not in result.stderr
    assert path.read_bytes() == before
    result = btuf("new", tmp_path / "nowhere" / "t.toml")
    assert result.returncode == 2 and "no such folder" in result.stderr


def test_python_m_and_no_traceback_on_usage_errors(tmp_path):
    import sys

    proc = subprocess.run([sys.executable, "-m", "btuf_cli", "--version"], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.startswith("btuf ")
    proc = subprocess.run([sys.executable, "-m", "btuf_cli", "add-action"], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Missing argument" in proc.stderr


EDITS = [
    (["add-action", "t.toml", "Wait"], "a2"),
    (["move", "t.toml", "a1", "--in", "sq1"], ""),
    (["set", "t.toml", "a1", "ticks=2"], ""),
    (["set", "t.toml", "sq1", "--reactive", "--label", "L"], ""),
    (["replace", "t.toml", "a1", "SetFact", "--param", "ticks=0"], ""),
    (["undo", "t.toml"], ""),
    (["set", "t.toml", "require-goal", "true"], ""),
]


@pytest.mark.parametrize("argv, printed", EDITS, ids=[" ".join(a[:1] + a[2:]) for a, _ in EDITS])
def test_editing_imports_no_heavy_modules(tmp_path, argv, printed):
    for setup in (["new", "t.toml"], ["add-action", "t.toml", "Wait"], ["add-node", "t.toml", "sequence"]):
        subprocess.run([btuf_executable(), *setup], cwd=tmp_path, check=True, capture_output=True)
    heavy = ("py_trees", "pybullet", "numpy", "scipy", "movement_primitives", "pytransform3d", "graphviz", "pydantic",
             "rich", "defusedxml", "xml.etree.ElementTree", "pyexpat", "behaviortreepy", "btuf_cli.interchange",
             "btuf_cli.pictures.render")
    proc, loaded, _ = modules_loaded(argv, tmp_path, heavy)
    assert proc.stdout.strip() == printed
    assert loaded == [], proc.stderr


def test_redo_imports_no_heavy_modules(tmp_path):
    for setup in (["new", "t.toml"], ["add-action", "t.toml", "Wait"], ["undo", "t.toml"]):
        subprocess.run([btuf_executable(), *setup], cwd=tmp_path, check=True, capture_output=True)
    proc, loaded, _ = modules_loaded(["redo", "t.toml"], tmp_path,
                                     ("py_trees", "pybullet", "numpy", "rich", "btuf_cli.pictures.render"))
    assert proc.returncode == 0, proc.stderr
    assert loaded == []


def test_one_shot_output_survives_the_quick_exit(tmp_path):
    """The quick exit flushes stdout first: a pipe gets every id and byte, and a reader
    that goes away early costs no traceback."""
    subprocess.run([btuf_executable(), "new", "t.toml"], cwd=tmp_path, check=True)
    added = [subprocess.run([btuf_executable(), "add-action", "t.toml", "Wait"], cwd=tmp_path, check=True,
                            capture_output=True, text=True).stdout for _ in range(3)]
    assert added == ["a1\n", "a2\n", "a3\n"]
    tree = edits.new_guided("big")
    for _ in range(2000):
        tree, _ = edits.add_leaf(tree, "action", "Wait")
    store.write_atomic(tmp_path / "big.toml", store.dumps(tree))
    show = subprocess.run([btuf_executable(), "show", "big.toml", "--json"], cwd=tmp_path, capture_output=True, text=True)
    assert show.returncode == 0 and len(show.stdout) > 256 * 1024  # well over a pipe's buffer
    assert json.loads(show.stdout)["name"] == "big"
    proc = subprocess.run(f"'{btuf_executable()}' show big.toml --json | head -c 1", shell=True, cwd=tmp_path,
                          capture_output=True, text=True)
    assert proc.stdout == "{" and proc.stderr == ""


@pytest.mark.parametrize("args", [("export", "t.toml", "-o", "t.xml"), ("import", "t.xml", "-o", "u.toml")])
def test_export_and_import_load_no_simulator_and_no_bt_cpp(tmp_path, args):
    """XML goes through defusedxml; py_trees, simulators and BehaviorTree.CPP stay out."""
    subprocess.run([btuf_executable(), "new", "t.toml"], cwd=tmp_path, check=True)
    subprocess.run([btuf_executable(), "export", "t.toml", "-o", "t.xml"], cwd=tmp_path, check=True)
    proc, loaded, _ = modules_loaded(args, tmp_path, ("py_trees", "pybullet", "numpy", "behaviortreepy", "rich"))
    assert proc.returncode == 0, proc.stderr
    assert loaded == []
