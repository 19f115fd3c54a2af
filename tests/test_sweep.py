"""btuf sweep and run --vary/--grid/--disturb without physics: the variation, the
results file, the report, and the one-line errors (exit 2) for bad input."""

from __future__ import annotations

import json
import sys
import types

import pytest

from btuf_cli.errors import BtufError
from btuf_cli.sweeps import report, results, variation
from btuf_testing import run_btuf

VARIABLES = {"object.mass": (0.001, 5.0, "kg"), "obstacle.probability": (0.0, 1.0, ""),
             "object.position.x": (-0.5, 0.5, "m")}


def parse(vary=(), grid=(), disturb=()):
    return variation.parse(list(vary), list(grid), list(disturb), VARIABLES, "pybullet")


def test_values_ranges_and_grids_are_parsed():
    v = parse(["object.mass=0.2", "object.position.x=-0.06..0.06"], ["obstacle.probability=0,0.5,1"])
    assert v.fixed == (("object.mass", 0.2),)
    assert v.ranges == (("object.position.x", -0.06, 0.06),)
    assert v.cells() == [{"obstacle.probability": p} for p in (0.0, 0.5, 1.0)]
    assert v.as_dict()["vary"] == {"object.mass": 0.2, "object.position.x": [-0.06, 0.06]}


@pytest.mark.parametrize("vary, grid, words", [
    (["object.mas=0.2"], [], "unknown scene field 'object.mas'; variable fields: object.mass, "),
    (["object.mass"], [], "expected PATH=VALUE or PATH=LOW..HIGH"),
    (["object.mass=heavy"], [], "'heavy' is not a number"),
    (["object.mass=0.5..0.1"], [], "the low end is above the high end"),
    (["object.mass=9"], [], "out of range [0.001, 5]"),
    (["object.mass=0.1,0.2"], [], "use --grid object.mass=0.1,0.2"),
    (["object.mass=0.1"], ["object.mass=0.2,0.3"], "given twice"),
    ([], ["object.mass=0.1,0.1"], "a value is given twice"),
    ([], ["object.mass=nan"], "not a finite number"),
    ([], ["object.mass=1,2", "obstacle.probability=0,1", "object.position.x=0,0.1"], "at most two axes"),
])
def test_bad_specs_say_what_is_wrong(vary, grid, words):
    with pytest.raises(BtufError) as caught:
        parse(vary, grid)
    assert words in str(caught.value) and caught.value.code == 2


def test_a_simulator_without_variable_fields_refuses_vary():
    with pytest.raises(BtufError, match="cannot vary scene fields"):
        variation.parse(["object.mass=1"], [], [], None, "null")


def test_a_range_is_drawn_per_seed_the_same_everywhere():
    v = parse(["object.mass=0.05..0.5", "obstacle.probability=0.5"], ["object.position.x=0,0.1"])
    first = [v.overrides(seed, cell) for cell in v.cells() for seed in range(20)]
    assert first == [v.overrides(seed, cell) for cell in v.cells() for seed in range(20)]
    masses = [o["object.mass"] for o in first[:20]]
    assert all(0.05 <= m <= 0.5 for m in masses) and len(set(masses)) == 20
    assert masses == [o["object.mass"] for o in first[20:]]  # the same draw in every cell (paired)
    assert {o["object.position.x"] for o in first} == {0.0, 0.1}
    assert v.overrides(3, {}) | {} == {"object.mass": masses[3], "obstacle.probability": 0.5}
    assert variation.Variation().overrides(0, {}) is None


def test_wilson_interval_matches_the_formula_at_known_points():
    assert report.wilson(0, 10) == pytest.approx((0.0, 0.27753), abs=1e-5)
    assert report.wilson(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    assert report.wilson(100, 100) == pytest.approx((0.96301, 1.0), abs=1e-5)
    assert report.wilson(0, 0) == (0.0, 1.0)


def record(tree, episode, ok, node=None, reason=None, cell=0, ticks=10):
    return {"tree": tree, "cell": cell, "episode": episode, "seed": episode, "vary": {},
            "result": "SUCCESS" if ok else "FAILURE", "ticks": ticks, "sim_time": ticks / 30,
            "failed_node": node, "reason": reason, "goal_met": ok or None, "world": {}}


def test_report_per_tree_paired_and_common_failure():
    recs = [record(0, e, e % 2 == 0, "a2", "blocked" if e != 3 else "other") for e in range(6)]
    recs += [record(1, e, True, ticks=20) for e in range(6)]
    built = report.build(list(reversed(recs)), ["plain", "chained"], [{}], 12, {"scene": "s", "episodes": 6})
    assert built == report.build(recs, ["plain", "chained"], [{}], 12, {"scene": "s", "episodes": 6})
    plain, chained = built["summary"]
    assert (plain["successes"], plain["episodes"], plain["success_rate"]) == (3, 6, 0.5)
    assert plain["common_failure"] == {"node": "a2", "reason": "blocked", "count": 3}
    assert chained["mean_ticks"] == 20 and chained["common_failure"] is None
    assert built["paired"] == [{"a": "plain", "b": "chained", "episodes": 6, "both": 3, "only_a": 0, "only_b": 3,
                                "neither": 0}]
    assert built["complete"] and "cells" not in built


def test_report_per_grid_cell():
    recs = [record(0, e, c == 1, "a1", "x", cell=c) for c in (0, 1) for e in range(3)]
    built = report.build(recs, ["t"], [{"object.mass": 0.1}, {"object.mass": 0.5}], 8, {})
    assert [c["trees"][0]["success_rate"] for c in built["cells"]] == [0.0, 1.0]
    assert not built["complete"] and built["finished_episodes"] == 6


def episodes_in(path) -> list[int]:
    """The episodes of a results file's lines, in their order."""
    return [json.loads(line)["episode"] for line in path.read_bytes().splitlines()[1:]]


#: A plan that takes the records ``record`` makes (seed = episode, nothing drawn).
PLAN = results.Plan(trees=2, cells=2, episodes=100, seed=0, drawn=lambda c, e: {})


def whole_lines(path) -> tuple[dict | None, list[dict], int]:
    """(header, the finished episodes' records, the intact part's length) as a resumed sweep
    reads them."""
    found, _, _ = results.header(path)
    records: list[dict] = []
    _, keep = results.scan(path, PLAN, records.append)
    return found, records, keep


def test_results_file_survives_a_torn_last_line(tmp_path):
    path = tmp_path / "r.jsonl"
    header = {"btuf_sweep": results.FORMAT, "trees": []}
    out = results.Appender(path, header, 0)
    out.add(record(0, 0, True))
    out.close()
    with open(path, "ab") as handle:
        handle.write(b'{"tree": 0, "cell"')  # a crash in the middle of a line
    found, recs, keep = whole_lines(path)
    assert found == header and len(recs) == 1 and keep < path.stat().st_size
    out = results.Appender(path, header, keep)
    out.add(record(0, 1, False))
    out.close()
    assert episodes_in(path) == [0, 1]
    assert path.read_bytes().count(b"\n") == 3


def test_results_file_of_something_else_is_refused(tmp_path):
    path = tmp_path / "r.jsonl"
    path.write_text('{"a": 1}\n')
    with pytest.raises(BtufError, match="not a btuf sweep results file"):
        results.header(path)


# --- through the command line (exit 2 before any episode runs) ---------------------

@pytest.fixture
def tree(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run_btuf("new", "t.toml")[0] == 0
    assert run_btuf("add-action", "t.toml", "ReachObjectWithArm")[0] == 0
    return tmp_path / "t.toml"


def unchanged(tree):
    before = tree.read_bytes(), (tree.parent / ".t.toml.history").read_bytes()
    return lambda: (tree.read_bytes(), (tree.parent / ".t.toml.history").read_bytes()) == before


@pytest.mark.parametrize("args, words", [
    (["--vary", "object.weight=1"], "unknown scene field 'object.weight'; variable fields: object.mass, object.friction"),
    (["--grid", "object.mass=1,,2"], "is not a number"),
    (["--vary", "obstacle.probability=0.5", "--scene", "pick_place"], "the scene has no [obstacle]"),
    (["--disturb", "object.kick@3"], "disturbance 'object.kick@3' is not understood; forms: obstacle.appear@WHEN"),
    (["--disturb", "object.impulse=1,2@3"], "object.impulse takes 3 value(s)"),
    (["--disturb", "obstacle.appear@", "--scene", "pick_place_obstacle"], "say when"),
    (["--disturb", "obstacle.appear@1", "--scene", "pick_place"], "the scene has no obstacle to disturb"),
])
@pytest.mark.parametrize("command", ["run", "sweep"])
def test_bad_variation_is_one_line_and_exit_2(tree, args, words, command):
    same = unchanged(tree)
    extra = ["--episodes", "2"] + (["-o", "r.json"] if command == "sweep" else [])
    code, out, err = run_btuf(command, tree, *extra, *args)
    assert code == 2 and out == "" and err.count("\n") == 1 and err.startswith("btuf: error: ")
    assert words in err, err
    assert same() and not (tree.parent / "r.results.jsonl").exists()


def test_run_refuses_a_grid_with_snapshots(tree):
    code, _, err = run_btuf("run", tree, "--episodes", "1", "--grid", "object.mass=0.1,0.2", "--snapshot", "pics")
    assert code == 2 and "--grid and --snapshot cannot be combined" in err and not (tree.parent / "pics").exists()


def test_executor_ray_without_ray_says_how_to_install(tree, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if it were not installed
    code, _, err = run_btuf("sweep", tree, "--episodes", "1", "-o", "r.json", "--executor", "ray")
    assert code == 2 and "pip install 'btuf-cli[ray]'" in err and err.count("\n") == 1


SETTINGS_FRAME = b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"  # what a gRPC server answers first


def _answering(reply: bytes):
    """A server on 127.0.0.1 that reads what it is sent, answers ``reply`` and hangs up."""
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()

    def serve():
        while True:
            try:
                peer, _ = server.accept()
            except OSError:
                return
            with peer:
                peer.recv(64)
                peer.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    return server


@pytest.fixture
def listening():
    """``ray://127.0.0.1:PORT`` of a server that answers as gRPC does (an HTTP/2 SETTINGS frame)."""
    server = _answering(SETTINGS_FRAME)
    yield f"ray://127.0.0.1:{server.getsockname()[1]}"
    server.close()


@pytest.mark.parametrize("flag, env, address, cpus", [
    ([], None, "local", 1),  # a cluster of its own, even where `ray start` left one running,
    #                          of no more CPUs than episodes (or cores), as --jobs
    ([], "CLUSTER", "CLUSTER", None),  # RAY_ADDRESS, as every Ray program reads it
    (["--address", "auto"], "CLUSTER", "auto", None),  # --address wins
])
def test_the_ray_cluster_comes_from_address_then_ray_address_then_a_local_one(tree, monkeypatch, listening, flag,
                                                                              env, address, cpus):
    env, address = (listening if value == "CLUSTER" else value for value in (env, address))
    calls = []

    def init(**kwargs):
        calls.append(kwargs)
        raise ConnectionError("no cluster here")

    monkeypatch.setitem(sys.modules, "ray", types.SimpleNamespace(init=init))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    if env:
        monkeypatch.setenv("RAY_ADDRESS", env)
    same = unchanged(tree)
    code, _, err = run_btuf("sweep", tree, "--episodes", "1", "-o", "r.json", "--executor", "ray", "--jobs", "2", *flag)
    assert [(c["address"], c["num_cpus"]) for c in calls] == [(address, cpus)]
    where = "" if address == "local" else f" at {address}"
    assert code == 2 and err == f"btuf: error: --executor ray: cannot start or reach Ray{where}: " \
                                 "ConnectionError: no cluster here\n"
    assert same() and not (tree.parent / "r.json").exists()
    assert not (tree.parent / "r.results.jsonl").exists()  # a second try needs no --resume


def test_a_cluster_address_that_takes_no_connection_is_exit_2_at_once(tree, monkeypatch):
    import socket

    pytest.importorskip("ray")
    with socket.socket() as closed:  # a port nothing listens on
        closed.bind(("127.0.0.1", 0))
        port = closed.getsockname()[1]
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    same = unchanged(tree)
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        code, _, err = run_btuf("sweep", tree, "--episodes", "1", "-o", "r.json", "--executor", "ray",
                                "--address", address)
        assert code == 2 and err == f"btuf: error: --executor ray: cannot reach Ray at {address}: Connection refused\n"
    assert same() and not (tree.parent / "r.results.jsonl").exists()


@pytest.mark.parametrize("reply, words", [
    (b"HTTP/1.0 400 Bad Request\r\nServer: web\r\n\r\n", "it answered 'HTTP/1.0 400 Bad Request'"),
    (b"SSH-2.0-OpenSSH_9.2\r\n", "it answered 'SSH-2.0-OpenSSH_9.2'"),
    (b"", "it closed the connection"),
])
def test_an_address_that_answers_but_not_as_ray_is_exit_2_at_once(tree, monkeypatch, reply, words):
    """Ray retries such an address without end, and Ctrl-C cannot stop it while it does: a
    web server on the port hung the sweep for 12 minutes, until kill -9."""
    import time

    calls = []
    monkeypatch.setitem(sys.modules, "ray", types.SimpleNamespace(init=lambda **kw: calls.append(kw)))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    same = unchanged(tree)
    server = _answering(reply)
    try:
        address = f"127.0.0.1:{server.getsockname()[1]}"
        t0 = time.monotonic()
        code, _, err = run_btuf("sweep", tree, "--episodes", "1", "-o", "r.json", "--executor", "ray",
                                "--address", address)
        assert time.monotonic() - t0 < 4
    finally:
        server.close()
    assert code == 2 and err == f"btuf: error: --executor ray: {address} is not a Ray cluster: {words}\n"
    assert calls == [] and same() and not (tree.parent / "r.results.jsonl").exists()


def test_an_address_that_answers_in_http2_is_left_to_ray(tree, monkeypatch):
    """A gRPC server (Ray's cluster, Ray's client server) answers the HTTP/2 greeting with a
    SETTINGS frame, as a real Ray head did here (b"\\x00\\x00\\x18\\x04..."): Ray takes it from there."""
    def init(**kwargs):
        raise ConnectionError("no cluster here")

    monkeypatch.setitem(sys.modules, "ray", types.SimpleNamespace(init=init))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    server = _answering(SETTINGS_FRAME)
    try:
        address = f"ray://127.0.0.1:{server.getsockname()[1]}"
        code, _, err = run_btuf("sweep", tree, "--episodes", "1", "-o", "r.json", "--executor", "ray",
                                "--address", address)
    finally:
        server.close()
    assert code == 2 and err == f"btuf: error: --executor ray: cannot start or reach Ray at {address}: " \
                                 "ConnectionError: no cluster here\n"


def test_a_silent_address_is_left_to_ray(tree, monkeypatch):
    """A peer that takes the connection and says nothing may be a cluster slow to answer."""
    import socket

    from btuf_cli.sweeps import executor

    calls = []
    monkeypatch.setitem(sys.modules, "ray", types.SimpleNamespace(init=lambda **kw: calls.append(kw) or 1 / 0))
    monkeypatch.setattr(executor, "ANSWER_WAIT", 0.2)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        address = f"127.0.0.1:{server.getsockname()[1]}"
        code, _, err = run_btuf("sweep", tree, "--episodes", "1", "-o", "r.json", "--executor", "ray",
                                "--address", address)
    assert code == 2 and [c["address"] for c in calls] == [address] and "ZeroDivisionError" in err


def test_ctrl_c_right_after_a_line_is_written_keeps_the_file(tmp_path, monkeypatch):
    """The line is in the file once ``os.write`` returns: a Ctrl-C during its fsync must not
    make the file look empty and be removed."""
    import os

    path = tmp_path / "r.results.jsonl"
    appender = results.Appender(path, {"btuf_sweep": results.FORMAT}, 0)
    real = os.fsync

    def interrupted(fd):
        real(fd)
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        appender.add({"episode": 0})
    monkeypatch.setattr(os, "fsync", real)
    appender.close()
    assert episodes_in(path) == [0]
    empty = results.Appender(tmp_path / "e.results.jsonl", {"btuf_sweep": results.FORMAT}, 0)
    empty.close()  # created, no episode: removed
    assert not (tmp_path / "e.results.jsonl").exists()


def test_ctrl_c_before_an_episode_finished_leaves_no_results_file(tree, monkeypatch):
    from btuf_cli.sweeps import executor

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(executor, "run", interrupted)
    code, _, err = run_btuf("sweep", tree, "--episodes", "1", "-o", "r.json", "--scene", "pick_place")
    assert code == 130 and err.endswith("btuf: interrupted before an episode finished; nothing was written\n")
    assert not (tree.parent / "r.results.jsonl").exists() and not (tree.parent / "r.json").exists()


def test_results_of_an_earlier_or_other_sweep_are_not_overwritten(tree):
    base = ["sweep", tree, "--episodes", "1", "-o", "r.json", "--scene", "pick_place"]
    (tree.parent / "r.results.jsonl").write_text(json.dumps({"btuf_sweep": 1, "other": True}) + "\n"
                                                 + json.dumps({"tree": 0, "cell": 0, "episode": 0}) + "\n")
    kept = (tree.parent / "r.results.jsonl").read_bytes()
    code, _, err = run_btuf(*base)
    assert code == 2 and "add --resume to continue it" in err
    code, _, err = run_btuf(*base, "--resume")
    assert code == 2 and "holds a different sweep (other trees; another simulator" in err
    assert "written by an earlier btuf" in err and err.count("\n") == 1
    assert (tree.parent / "r.results.jsonl").read_bytes() == kept


def test_a_results_file_that_holds_no_episode_is_started_afresh(tree):
    """A sweep killed (kill -9) before its first episode leaves the header alone: there is
    nothing to resume and nothing to lose, so the next sweep starts over, saying so."""
    assert run_btuf("new", "w.toml")[0] == 0 and run_btuf("add-action", "w.toml", "Wait")[0] == 0
    (tree.parent / "r.results.jsonl").write_text(json.dumps({"btuf_sweep": 1, "other": True}) + "\n")
    code, _, err = run_btuf("sweep", "w.toml", "--episodes", "1", "-o", "r.json", "--simulator", "null")
    assert code == 0, err
    assert "btuf: note: r.results.jsonl held no finished episode; starting it afresh" in err
    header, records, _ = whole_lines(tree.parent / "r.results.jsonl")
    assert "other" not in header and len(records) == 1


def test_a_results_file_names_the_scene_file_and_the_software_it_was_run_with(tmp_path):
    """--resume must not pair episodes of an edited scene file, or of another version of a
    plugin, with those already run: the header holds both, and the refusal says what differs."""
    from btuf_cli.plugins.registry import PluginInfo

    scene = tmp_path / "s.toml"
    scene.write_text("format = 1\n")
    registry = types.SimpleNamespace(plugins=[
        PluginInfo("builtin", "btuf_cli.plugins.builtin", "btuf-cli", "0.1.0", builtin=True),
        PluginInfo("pybullet", "btuf_pybullet.plugin", "btuf-pybullet", "0.1.0"),
        PluginInfo("broken", "broken", "btuf-broken", "9", error="ImportError")])
    then = results.provenance(str(scene), registry)
    assert then["software"] == {"btuf-cli": "0.1.0", "btuf-pybullet": "0.1.0"}
    assert results.provenance(str(scene), registry) == then
    scene.write_text("format = 1\nname = 'edited'\n")
    registry.plugins[1].version = "0.2.0"
    now = results.provenance(str(scene), registry)
    assert results.differences({"seed": 0, **then}, {"seed": 0, **now}) == (
        "the scene file changed; btuf-pybullet 0.1.0 then, 0.2.0 now")
    assert results.differences({"seed": 0, **now}, {"seed": 1, **now}) == "other seeds"
    assert results.provenance(None, registry)["scene_sha256"] is None  # a simulator without scene files


@pytest.mark.parametrize("args, words", [
    (["--episodes", "0"], "--episodes must be at least 1"),
    (["--episodes", "1", "--executor", "spark"], "--executor must be one of local, ray"),
    (["--episodes", "1", "--address", "x:1"], "--address is for --executor ray"),
    (["--episodes", "1", "--results", "r.json"], "three different files"),
])
def test_bad_sweep_options(tree, args, words):
    code, _, err = run_btuf("sweep", tree, "-o", "r.json", *args)
    assert code == 2 and words in err


def test_the_sweep_never_writes_over_a_tree(tree):
    code, _, err = run_btuf("sweep", tree, "--episodes", "1", "-o", "x.json", "--picture", tree)
    assert code == 2 and "is the tree" in err


def test_commands_import_no_sweep_machinery():
    import subprocess

    code = ("import sys, btuf_cli.cli\n"
            "print(' '.join(m for m in ('matplotlib', 'ray', 'btuf_cli.sweeps.variation', 'btuf_cli.sweeps.plot')"
            " if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == "", proc.stdout + proc.stderr


# --- --resume with a results file that cannot be trusted ----------------------------


SWEPT = ["sweep", "w.toml", "--simulator", "null", "--episodes", "10", "-o", "r.json"]


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    import os

    folder = tmp_path_factory.mktemp("swept")
    cwd = os.getcwd()
    os.chdir(folder)  # the tree is named as a person names it, relative to the folder
    try:
        for argv in (["new", "w.toml"], ["add-action", "w.toml", "Wait"], SWEPT):
            assert run_btuf(*argv)[0] == 0
    finally:
        os.chdir(cwd)
    return folder


@pytest.fixture
def swept(finished_sweep, tmp_path, monkeypatch):
    """A finished sweep of 10 episodes in the null world: (its command line, its results
    file: the header on line 1, episode N on line N + 2)."""
    import shutil

    shutil.copytree(finished_sweep, tmp_path, dirs_exist_ok=True)
    monkeypatch.chdir(tmp_path)
    return SWEPT, tmp_path / "r.results.jsonl"


def folder_files(folder) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def test_a_repeated_line_is_refused_naming_both_lines(swept):
    """btuf writes each episode once: a second line of it, the same or not, is not to be
    trusted (a repeated line made a report say "15 of 10")."""
    argv, path = swept
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines + lines[1:6]))  # episodes 0-4 again, the same
    before = folder_files(path.parent)
    code, _, err = run_btuf(*argv, "--resume")
    assert code == 2 and err == ("btuf: error: r.results.jsonl line 12: episode 0 of tree 0 is on line 2 too "
                                 "(a results file holds each episode once)\n"), err
    assert folder_files(path.parent) == before


def _replace(number, **fields):
    """The results file with fields of line ``number`` changed."""
    def change(lines):
        lines[number - 1] = json.dumps({**json.loads(lines[number - 1]), **fields}) + "\n"
        return lines
    return change


def _line(number, text):
    def change(lines):
        lines[number - 1] = text
        return lines
    return change


@pytest.mark.parametrize("change, words", [
    (lambda lines: lines + [json.dumps({**json.loads(lines[4]), "result": "FAILURE"}) + "\n"],
     "line 12: episode 3 of tree 0 is on line 5 too (a results file holds each episode once)"),
    (_replace(11, episode=12), "line 11: episode: 12 is out of range (0 to 9)"),
    (_replace(11, cell=1), "line 11: cell: 1 is out of range (0 to 0)"),
    (_replace(6, tree=[0]), "line 6: tree: [0] is not a whole number"),
    (_replace(6, seed=99), "line 6: seed: 99 is not the seed of episode 4 (4)"),
    (_replace(6, vary={"object.mass": 1.0}), "line 6: vary: {'object.mass': 1.0} is not what episode 4 draws"),
    (_replace(6, result="WON"), "line 6: result: 'WON' is not one of SUCCESS, FAILURE"),
    (_replace(6, ticks=-1), "line 6: ticks: -1 is out of range (at least 0)"),
    (_replace(6, sim_time=float("nan")), "line 6: sim_time: not a finite number"),
    (_replace(6, world=[]), "line 6: world: [] is not a JSON object"),
    (_replace(6, extra=1), "line 6: unknown field 'extra'"),
    (_line(5, "not json\n"), "line 5: not JSON (Expecting value)"),
    (_line(6, "[]\n"), "line 6: not a JSON object ([])"),
    (_line(6, "{}\n"), "line 6: no field 'tree'"),
    (_line(6, "\n"), "line 6: an empty line"),
    (lambda lines: _line(6, lines[5].replace('"ticks":2', '"ticks":' + "9" * 5000))(lines),
     "line 6: ticks: not a finite number"),
    (lambda lines: _line(6, lines[5].replace('"world":null', '"world":' + "[" * 100000 + "]" * 100000))(lines),
     "line 6: nested too deeply"),
])
def test_a_line_that_cannot_be_trusted_is_refused_with_its_number(swept, change, words):
    """Never counted, never silently dropped (with the lines after it): exit 2, one line,
    every file as it was."""
    argv, path = swept
    path.write_text("".join(change(path.read_text().splitlines(keepends=True))))
    before = folder_files(path.parent)
    code, out, err = run_btuf(*argv, "--resume")
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert err.startswith(f"btuf: error: r.results.jsonl {words}"), err
    assert folder_files(path.parent) == before


def test_without_resume_a_damaged_results_file_is_still_an_earlier_sweep(swept):
    """What to do comes first: --resume; the line that cannot be trusted is said then."""
    argv, path = swept
    path.write_text(path.read_text().replace('"episode":4', '"episode":"4"'))
    code, _, err = run_btuf(*argv)
    assert code == 2 and "holds an earlier sweep; add --resume to continue it, or remove it" in err


def test_a_torn_last_line_is_run_again(swept):
    argv, path = swept
    path.write_bytes(path.read_bytes()[:-20])  # the last episode's line lost its end
    code, _, err = run_btuf(*argv, "--resume")
    assert code == 0, err
    assert "resuming: 9 of 10 episodes done, 1 to run" in err
    assert episodes_in(path) == list(range(10))


def test_a_file_that_is_no_results_file_is_left_alone(swept):
    argv, path = swept
    notes = path.parent / "notes.txt"
    for text in (b"my notes\nsecond line\n", b"one line, no newline", b"\x89PNG\r\n\x1a\n\x00"):
        notes.write_bytes(text)
        code, _, err = run_btuf(*argv, "--results", "notes.txt", "--resume")
        assert code == 2 and err == ("btuf: error: notes.txt: exists and is not a btuf sweep results file; "
                                     "write the results elsewhere (or remove it)\n"), err
        assert notes.read_bytes() == text


def test_a_sweep_writes_no_line_that_resume_would_refuse():
    plan = results.Plan(trees=1, cells=1, episodes=2, seed=0, drawn=lambda c, e: {})
    good = {"tree": 0, "cell": 0, "episode": 1, "seed": 1, "vary": {}, "result": "SUCCESS", "ticks": 3,
            "sim_time": 0.1, "failed_node": None, "reason": None, "goal_met": None, "world": None}
    assert results.written(good, plan) == good
    blown_up = results.written({**good, "world": {"object": [float("nan"), 0.0, 0.0]}}, plan)
    assert blown_up["world"] == {"error": "the end state holds a number that is not finite"}
    with pytest.raises(BtufError, match="episode with seed 1: cannot be recorded: .*sim_time: not a finite") as caught:
        results.written({**good, "sim_time": float("inf")}, plan)
    assert caught.value.code == 3  # the simulator's fault, not the user's


def test_a_header_with_unreadable_software_versions_is_one_line():
    said = results.differences({"software": "0.1.0"}, {"software": {"btuf-cli": "0.1.0"}})
    assert said.endswith("no readable software versions")
    said = results.differences({"software": {"btuf-cli": "0.1\n0"}}, {"software": {"btuf-cli": "0.1.0"}})
    assert "\n" not in said and "'0.1\\n0' then, 0.1.0 now" in said
