"""Worker processes and huge episode counts: no worker imports a module from the folder
btuf runs in, and ``--episodes`` of any size runs in the memory of a few.

Subprocess tests run the installed ``btuf`` (null world) from a folder that holds
modules named as those of Python's standard library (and py_trees), each of which
leaves a mark when imported.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import resource
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from btuf_testing import btuf_executable

SHADOWS = ("pickle", "socket", "multiprocessing", "json", "struct", "select", "selectors", "threading", "queue",
           "signal", "weakref", "copyreg", "types", "traceback", "random", "dataclasses", "typing", "enum",
           "functools", "collections", "tempfile", "shutil", "fractions", "tomllib", "py_trees")


@pytest.fixture
def shadowed(tmp_path, btuf):
    """(folder with the shadowing modules and a null-world tree t.toml, folder of marks)."""
    folder, marks = tmp_path / "here", tmp_path / "marks"
    folder.mkdir()
    marks.mkdir()
    btuf("new", "t.toml", cwd=folder, check=0)
    btuf("add-action", "t.toml", "Idler", cwd=folder, check=0)
    for name in SHADOWS:  # builtins only: the module must not itself import what it shadows
        (folder / f"{name}.py").write_text(f"open({str(marks / name)!r}, 'w').close()\n")
    return folder, marks


@pytest.mark.parametrize("args", [
    ["run", "t.toml", "--simulator", "null", "--episodes", "2", "--jobs", "2"],
    ["sweep", "t.toml", "--simulator", "null", "--episodes", "2", "--jobs", "2", "-o", "r.json"],
], ids=["run", "sweep"])
def test_workers_never_import_from_the_current_folder(shadowed, btuf, args):
    folder, marks = shadowed
    proc = btuf(*args, cwd=folder)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in marks.iterdir()) == []


@pytest.mark.slow  # a Ray cluster takes seconds to start
def test_ray_workers_never_import_from_the_current_folder(shadowed, btuf):
    pytest.importorskip("ray")
    folder, marks = shadowed
    proc = btuf("sweep", "t.toml", "--simulator", "null", "--episodes", "2", "--executor", "ray", "--jobs", "2",
                "-o", "r.json", cwd=folder)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in marks.iterdir()) == []
    assert (folder / "r.json").exists()


def test_graphviz_is_never_found_in_the_current_folder(tmp_path, monkeypatch):
    from btuf_cli.errors import BtufError
    from btuf_cli.pictures import render

    fake = tmp_path / "dot"
    fake.write_text("#!/bin/sh\ntouch ran\n")
    fake.chmod(0o755)
    monkeypatch.chdir(tmp_path)
    for path in ("", f"{os.pathsep}{tmp_path / 'none'}", f".{os.pathsep}bin"):  # empty and relative entries
        monkeypatch.setenv("PATH", path)
        with pytest.raises(BtufError, match="Graphviz's `dot` is not on PATH"):
            render.find_dot()
    monkeypatch.setenv("PATH", f"{os.pathsep}{tmp_path}")  # an absolute entry is the user's choice
    assert render.find_dot() == str(fake)


def test_safe_python_children_restores_the_environment(monkeypatch):
    from btuf_cli.children import safe_python_children

    monkeypatch.delenv("PYTHONSAFEPATH", raising=False)
    with safe_python_children():
        child = subprocess.run([sys.executable, "-c", "import sys; print(sys.flags.safe_path)"],
                               capture_output=True, text=True, check=True)
    assert child.stdout.strip() == "True" and "PYTHONSAFEPATH" not in os.environ


# --- huge --episodes ----------------------------------------------------------------


@pytest.mark.parametrize("command", ["run", "sweep"])
@pytest.mark.parametrize("count", [2**63, 2**64])
def test_an_episode_count_that_cannot_work_is_one_line_and_exit_2(shadowed, btuf, command, count):
    folder, _ = shadowed
    before = (folder / "t.toml").read_bytes(), (folder / ".t.toml.history").read_bytes()
    extra = ["-o", "r.json"] if command == "sweep" else []
    proc = btuf(command, "t.toml", "--simulator", "null", "--episodes", count, *extra, cwd=folder)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr == "btuf: error: --episodes must be at most 9223372036854775807 (2**63-1)\n"
    assert ((folder / "t.toml").read_bytes(), (folder / ".t.toml.history").read_bytes()) == before
    assert not (folder / "r.results.jsonl").exists()


def _limited_memory():
    """At most 2 GiB of address space: a list of 10⁹ seeds or tasks would need far more."""
    resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))


def _interrupted(args, cwd: Path, ready) -> subprocess.CompletedProcess:
    """Run btuf in its own process group, under ``_limited_memory``, until ``ready()``
    says episodes have finished; then Ctrl-C, as a terminal sends it."""
    proc = subprocess.Popen([btuf_executable(), *map(str, args)], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_limited_memory)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None and not ready():
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:  # never leave workers behind
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    return subprocess.CompletedProcess(args, proc.returncode, out, err)


def _lines(folder: Path, pattern: str) -> int:
    return sum(p.read_bytes().count(b"\n") for p in folder.glob(pattern))


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_billion_episodes_run_one_by_one_and_stream_their_trace(shadowed, jobs):
    folder, _ = shadowed
    proc = _interrupted(["run", "t.toml", "--simulator", "null", "--episodes", 10**9, "--jobs", jobs,
                         "--trace", "trace.jsonl", "--json"], folder,
                        lambda: _lines(folder, ".trace.jsonl.*.tmp") >= 20)  # written as episodes end
    assert proc.returncode == 130, proc.stderr
    data = json.loads(proc.stdout)
    assert data["interrupted"] is True and data["result"] == "FAILURE" and data["episodes"] >= 2
    assert len(data["runs"]) == data["episodes"] and "runs_omitted" not in data
    episodes = [json.loads(line)["episode"] for line in (folder / "trace.jsonl").read_text().splitlines()]
    assert episodes == sorted(episodes) and len(set(episodes)) == data["episodes"]  # in order, every one
    assert f"of {data['episodes']} episodes succeeded" in proc.stderr


def test_a_sweep_of_a_billion_episodes_runs_one_by_one(shadowed):
    folder, _ = shadowed
    proc = _interrupted(["sweep", "t.toml", "--simulator", "null", "--episodes", 10**9, "--jobs", "2",
                         "-o", "r.json"], folder, lambda: _lines(folder, "r.results.jsonl") >= 10)
    assert proc.returncode == 130, proc.stderr
    kept = (folder / "r.results.jsonl").read_bytes().count(b"\n") - 1
    assert f"btuf: interrupted: {kept} of 1000000000 episodes are in r.results.jsonl" in proc.stderr


def test_a_resumed_sweep_reports_what_a_whole_one_does(shadowed, monkeypatch):
    from btuf_testing import run_btuf

    folder, _ = shadowed
    monkeypatch.chdir(folder)
    sweep = ["sweep", "t.toml", "--simulator", "null", "--episodes", "6", "-o"]
    assert run_btuf(*sweep, "whole.json")[0] == 0
    results = folder / "part.results.jsonl"
    assert run_btuf(*sweep, "part.json")[0] == 0
    lines = results.read_bytes().splitlines(keepends=True)
    results.write_bytes(b"".join(lines[:1] + lines[2:4]))  # episodes missing in the middle and at the end
    (folder / "part.json").unlink()
    (folder / "part.png").unlink()
    code, _, err = run_btuf(*sweep, "part.json", "--resume")
    assert code == 0 and "resuming: 2 of 6 episodes done, 4 to run" in err
    whole, part = (json.loads((folder / f"{n}.json").read_text()) for n in ("whole", "part"))
    assert {k: v for k, v in part.items() if k not in ("results", "picture")} == \
        {k: v for k, v in whole.items() if k not in ("results", "picture")}
    assert sorted(json.loads(line)["episode"] for line in results.read_text().splitlines()[1:]) == list(range(6))


# --- running totals against the lists they replace ---------------------------------


def _old_stats(records):
    """The list-based computation the running totals replace (btuf before them)."""
    from btuf_cli.sweeps.report import wilson

    n = len(records)
    ok = sum(r["result"] == "SUCCESS" for r in records)
    low, high = wilson(ok, n)
    failures = [r for r in records if r["result"] != "SUCCESS"]
    common = None
    if failures:
        node, count = Counter(r.get("failed_node") for r in failures).most_common(1)[0]
        reason = Counter(r.get("reason") for r in failures if r.get("failed_node") == node).most_common(1)[0][0]
        common = {"node": node, "reason": reason, "count": count}
    return {"episodes": n, "successes": ok, "success_rate": round(ok / n, 6) if n else None,
            "ci95": [round(low, 6), round(high, 6)],
            "mean_ticks": round(sum(r["ticks"] for r in records) / n, 3) if n else None,
            "mean_sim_time": round(sum(r["sim_time"] for r in records) / n, 6) if n else None,
            "common_failure": common}


def _old_build(records, trees, cells, planned, meta):
    records = sorted(records, key=lambda r: (r["tree"], r["cell"], r["episode"]))
    summary = [{"tree": t, **_old_stats([r for r in records if r["tree"] == i])} for i, t in enumerate(trees)]
    report = {"btuf_sweep_report": 1, **meta, "trees": trees, "planned_episodes": planned,
              "finished_episodes": len(records), "complete": len(records) == planned, "summary": summary}
    if len(cells) > 1:
        report["cells"] = [{"values": cell, "trees": [
            {"tree": t, **_old_stats([r for r in records if r["tree"] == i and r["cell"] == c])}
            for i, t in enumerate(trees)]} for c, cell in enumerate(cells)]
    if len(trees) > 1:
        pairs = []
        for a in range(len(trees)):
            for b in range(a + 1, len(trees)):
                by = {}
                for r in records:
                    by.setdefault((r["cell"], r["episode"]), {})[r["tree"]] = r["result"] == "SUCCESS"
                both = Counter((v[a], v[b]) for v in by.values() if a in v and b in v)
                pairs.append({"a": trees[a], "b": trees[b], "episodes": sum(both.values()), "both": both[True, True],
                              "only_a": both[True, False], "only_b": both[False, True], "neither": both[False, False]})
        report["paired"] = pairs
    return report


def _records(rng, trees, cells, episodes):
    out = []
    for t in range(trees):
        for c in range(cells):
            for e in range(episodes):
                ok = rng.random() < 0.4 + 0.2 * t
                node = None if ok else rng.choice(["a1", "a2", "c3"])
                out.append({"tree": t, "cell": c, "episode": e, "seed": e, "vary": {"object.mass": rng.uniform(0.1, 0.5)},
                            "result": "SUCCESS" if ok else "FAILURE", "ticks": rng.randint(1, 400),
                            "sim_time": rng.randint(1, 400) / 240, "failed_node": node,
                            "reason": None if ok else rng.choice(["blocked", "dropped"]), "goal_met": ok or None})
    return out


@pytest.mark.parametrize("trees, cells", [(1, 1), (3, 1), (2, 3)])
def test_the_running_report_is_the_list_based_one(trees, cells):
    from btuf_cli.sweeps import report

    rng = random.Random(trees * 10 + cells)
    records = _records(rng, trees, cells, 9)
    records = [r for r in records if rng.random() < 0.9]  # an unfinished sweep: some pairs incomplete
    names = [f"t{i}" for i in range(trees)]
    grid = [{"object.position.x": x / 10} for x in range(cells)] if cells > 1 else [{}]
    meta = {"scene": "s", "episodes": 9,
            "variation": {"vary": {}, "grid": {"object.position.x": [x / 10 for x in range(cells)]} if cells > 1 else {},
                          "disturb": []}}
    want = _old_build(records, names, grid, trees * cells * 9, meta)
    for _ in range(3):
        rng.shuffle(records)  # the order records end in does not matter
        assert report.build(records, names, grid, trees * cells * 9, meta) == want


def test_the_pictures_points_are_the_records_binned():
    from btuf_cli.sweeps import report

    rng = random.Random(7)
    records = _records(rng, 2, 1, 40)
    variation = {"vary": {"object.mass": [0.1, 0.5]}, "grid": {}, "disturb": []}
    totals = report.Report(["a", "b"], [{}], variation)
    for record in records:
        totals.add(record)
    built = totals.build(80, {"variation": variation})
    for t in range(2):
        path, points = totals.points(built, t)
        mine = [r for r in records if r["tree"] == t]
        groups = {}
        for r in mine:
            groups.setdefault(min(int((r["vary"]["object.mass"] - 0.1) / 0.05), 7), []).append(r)
        assert path == "object.mass"
        assert points == [(0.1 + (b + 0.5) * 0.05, _old_stats(groups[b])) for b in sorted(groups)]


def _old_summary(results, count, wall, has_goal):
    """``btuf run --episodes``'s report from the list of every episode (btuf before the tally)."""
    from btuf_cli.commands.run import _clean
    from btuf_cli.running.episodes import blamed, goal_met

    runs = [_clean(r) for r in results]
    failed = next((r for r in runs if r["result"] != "SUCCESS"), None)
    first = blamed(runs)
    successes = sum(r["result"] == "SUCCESS" for r in runs)
    held = sum(r["goal_met"] is True for r in runs)
    return {"result": "FAILURE" if failed or len(runs) < count else "SUCCESS", "ticks": sum(r["ticks"] for r in runs),
            "sim_time": round(sum(r["sim_time"] for r in runs), 6), "wall_time": round(wall, 6),
            "failed_node": first["failed_node"] if first else None,
            "reason": (f"seed {first['seed']}: {first['reason']}" if first else None),
            "suggestions": first["suggestions"] if first else [], "hints": first["hints"] if first else [],
            "episodes": len(runs), "successes": successes, "success_rate": round(successes / len(runs), 6),
            "goal_met": goal_met(runs), "goals": held, "goal_rate": round(held / len(runs), 6) if has_goal else None,
            "broken_promises": [{"seed": r["seed"], **p} for r in runs for p in r.get("broken_promises", [])],
            "runs": runs}


def _episode(rng, seed):
    result = rng.choice(["SUCCESS", "SUCCESS", "FAILURE"])
    met = rng.choice([True, False, None]) if result == "SUCCESS" else None
    return {"seed": seed, "result": result, "ticks": rng.randint(1, 50), "sim_time": rng.randint(1, 50) / 240,
            "wall_time": 0.01, "goal_met": met, "failed_node": None if met or result == "SUCCESS" else "a1",
            "reason": None if result == "SUCCESS" else f"why {seed}", "suggestions": [f"s{seed}"],
            "hints": [f"h{seed}"], "broken_promises": [{"node": "a1", "tick": seed}] if seed % 3 == 0 else [],
            "trace": [{"tick": 1}], "tracebacks": []}


@pytest.mark.parametrize("seed", range(4))
def test_the_run_tally_reports_what_the_list_of_episodes_did(seed):
    from btuf_cli.commands.run import _summary
    from btuf_cli.running.tally import RunTally

    rng = random.Random(seed)
    results = [_episode(rng, s) for s in range(12)]
    for count in (12, 15):  # every episode, or an interrupted run
        tally = RunTally()
        order = list(range(12))
        rng.shuffle(order)  # worker processes end episodes in any order
        for index in order:
            tally.add(index, results[index])
        assert _summary(tally, count, 1, 0.5, has_goal=True) == _old_summary(results, count, 0.5, True)


def test_a_run_lists_its_first_episodes_and_counts_them_all():
    from btuf_cli.commands.run import _summary
    from btuf_cli.running.tally import RunTally

    rng = random.Random(1)
    tally = RunTally(listed=3)
    results = [_episode(rng, s) for s in range(8)]
    for index in reversed(range(8)):
        tally.add(index, results[index])
    summary = _summary(tally, 8, 1, 0.5, has_goal=True)
    assert [r["seed"] for r in summary["runs"]] == [0, 1, 2] and summary["runs_omitted"] == 5
    assert summary["episodes"] == 8 and summary["ticks"] == sum(r["ticks"] for r in results)
    assert "trace" not in tally.kept[0]  # the trace goes to its file, never into the totals


def test_finished_episodes_are_a_prefix_and_a_few_beyond():
    from btuf_cli.sweeps.results import Finished

    done = Finished()
    for number in (2, 0, 5, 1, 3, 9):
        done.add(number)
    assert (done.prefix, done.beyond, len(done)) == (4, {5, 9}, 6)
    assert 3 in done and 5 in done and 4 not in done
    assert list(done.missing(11)) == [4, 6, 7, 8, 10]


def test_the_trace_file_is_in_episode_order_whatever_order_they_end_in(tmp_path):
    from btuf_cli.running.tracefile import TraceFile

    path = tmp_path / "trace.jsonl"
    traces = TraceFile(path)
    for index in (1, 3, 0, 2):
        traces.add(index, [{"episode": index}])
        assert not path.exists()  # put in place at the end, never half written
    assert traces.waiting == {}
    traces.finish()
    assert [json.loads(line)["episode"] for line in path.read_text().splitlines()] == [0, 1, 2, 3]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trace.jsonl"]


@pytest.mark.parametrize("args, words", [
    (["--repeat", "10001"], "--repeat must be at most 10000 (a run lists every repeat; use --episodes for more)"),
    (["--episodes", "10001", "--btlog", "run.btlog"], "--btlog holds every episode's log until the run ends: "
                                                      "at most 10000 episodes"),
])
def test_what_a_run_holds_until_its_end_is_bounded(shadowed, monkeypatch, args, words):
    from btuf_testing import run_btuf

    folder, _ = shadowed
    monkeypatch.chdir(folder)
    before = (folder / "t.toml").read_bytes(), (folder / ".t.toml.history").read_bytes()
    code, out, err = run_btuf("run", "t.toml", "--simulator", "null", *args)
    assert code == 2 and out == "" and err.count("\n") == 1 and err.startswith(f"btuf: error: {words}")
    assert ((folder / "t.toml").read_bytes(), (folder / ".t.toml.history").read_bytes()) == before
    assert not (folder / "run.btlog").exists()
