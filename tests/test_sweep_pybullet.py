"""btuf sweep in the real PyBullet world (slow): the thesis's phase-2 and phase-3 trees
under an obstacle that is there half of the time, the same results with --jobs 1,
--jobs 2 and Ray, --resume after kill -9, and physical disturbances."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from btuf_testing import btuf_executable
from sweepkit import build_trees

pytestmark = pytest.mark.slow

EPISODES = 3
#: Seeds 1-3 draw the obstacle in some episodes (1 and 2) and not in another (3).
SEEDS = ("--seed", "1", "--episodes", str(EPISODES))


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep")
    build_trees(path)
    return path


def sweep(folder, name, *extra, check=0):
    args = [btuf_executable(), "sweep", "pick_inspect_place.toml", "pick_inspect_place_obstacle.toml",
            "--scene", "pick_place_obstacle", *SEEDS, "--vary", "obstacle.probability=0.5",
            "-o", f"{name}.json", *extra]
    proc = subprocess.run(args, cwd=folder, capture_output=True, text=True)
    assert proc.returncode == check, proc.stderr
    return proc


def records(folder, name):
    lines = (folder / f"{name}.results.jsonl").read_text().splitlines()
    return sorted((json.loads(line) for line in lines[1:]), key=lambda r: (r["tree"], r["cell"], r["episode"]))


@pytest.fixture(scope="module")
def two_jobs(folder):
    sweep(folder, "jobs2", "--jobs", "2")
    return json.loads((folder / "jobs2.json").read_text())


def test_the_chained_tree_handles_the_obstacle_the_plain_one_fails_exactly_on_it(folder, two_jobs):
    plain, chained = two_jobs["summary"]
    assert chained["successes"] == chained["episodes"] == EPISODES
    runs = records(folder, "jobs2")
    present = {r["episode"]: "obstacle" in r["world"] for r in runs if r["tree"] == 1}
    assert 0 < sum(present.values()) < len(present)  # both kinds of episode are in the sample
    for r in runs:
        if r["tree"] == 0:
            assert (r["result"] == "SUCCESS") == (not present[r["episode"]]), r
    assert plain["successes"] == len(present) - sum(present.values())
    assert plain["common_failure"]["node"] == "a2" and "obstacle" in plain["common_failure"]["reason"]
    pair = two_jobs["paired"][0]
    assert (pair["only_a"], pair["neither"], pair["only_b"]) == (0, 0, sum(present.values()))
    assert (folder / "jobs2.png").read_bytes().startswith(b"\x89PNG")


def test_one_job_gives_the_same_episodes_and_the_same_report(folder, two_jobs):
    sweep(folder, "jobs1", "--jobs", "1")
    assert records(folder, "jobs1") == records(folder, "jobs2")
    report = json.loads((folder / "jobs1.json").read_text())
    assert {**report, "results": None, "picture": None} == {**two_jobs, "results": None, "picture": None}


def test_resume_after_kill_9_gives_the_same_report(folder, two_jobs):
    args = [btuf_executable(), "sweep", "pick_inspect_place.toml", "pick_inspect_place_obstacle.toml",
            "--scene", "pick_place_obstacle", *SEEDS, "--vary", "obstacle.probability=0.5",
            "-o", "killed.json", "--jobs", "2"]
    proc = subprocess.Popen(args, cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    results = folder / "killed.results.jsonl"
    half = EPISODES  # of two trees' episodes
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if results.exists() and results.read_bytes().count(b"\n") - 1 >= half:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers, at once
    proc.wait()
    done = results.read_bytes().count(b"\n") - 1
    assert half <= done < 2 * half, done
    assert not (folder / "killed.json").exists()
    resumed = sweep(folder, "killed", "--jobs", "2", "--resume")
    assert f"resuming: {done} of {2 * half} episodes done" in resumed.stderr
    assert records(folder, "killed") == records(folder, "jobs2")
    report = json.loads((folder / "killed.json").read_text())
    assert {**report, "results": None, "picture": None} == {**two_jobs, "results": None, "picture": None}


def test_ray_gives_the_same_episodes(folder, two_jobs):
    pytest.importorskip("ray")
    sweep(folder, "ray", "--executor", "ray", "--jobs", "2")
    assert records(folder, "ray") == records(folder, "jobs2")


def test_disturbances_act_physically_in_a_run(folder):
    def run(*extra):
        proc = subprocess.run([btuf_executable(), "run", "pick_inspect_place.toml", "--json", *extra],
                              cwd=folder, capture_output=True, text=True)
        assert proc.returncode == 1, proc.stderr
        return json.loads(proc.stdout)

    knocked = run("--scene", "pick_place", "--disturb", "object.impulse=0,1,0@LiftObjectFromTableWithArm+0.3")
    assert knocked["failed_node"] == "a4" and "not held" in knocked["reason"]
    assert knocked["world"]["object"]["moved"] > 0.5 and knocked["world"]["disturbances"][0]["time"] > 1.0
    appeared = run("--scene", "pick_place_obstacle", "--vary", "obstacle.probability=1",
                   "--disturb", "obstacle.appear@FreeArmFromUnderneathTable+1")
    assert appeared["failed_node"] == "a2" and "obstacle" in appeared["reason"]
    assert appeared["world"]["disturbances"] == [
        {"what": "obstacle.appear@FreeArmFromUnderneathTable+1", "time": pytest.approx(1.0, abs=0.05)}]


def test_far_out_on_the_table_the_idler_goes_home_after_a_short_retreat(folder):
    """13 cm further out, the Idler's retreat after the place ends short of its target
    height, at the edge of the arm's reach (it came 1.6 cm short); a retreat is only a way
    clear of the table before the joint move home, so it counts, and the run ends at home."""
    proc = subprocess.run([btuf_executable(), "run", "pick_inspect_place.toml", "--scene", "pick_place", "--seed", "13",
                           "--vary", "object.position.x=0.131811", "--json", "--trace", "far.trace.jsonl"],
                          cwd=folder, capture_output=True, text=True)
    result = json.loads(proc.stdout)
    assert proc.returncode == 0 and result["result"] == "SUCCESS", result["reason"]
    trace = [json.loads(line) for line in (folder / "far.trace.jsonl").read_text().splitlines()]
    assert [e["new"] for e in trace if e["node"] == "I1" and "check" not in e][-1] == "SUCCESS"


def living(group: int) -> list[str]:
    """The processes of a process group that still run (exited ones not yet reaped aside)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError):
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[2]) == group and fields[0] != "Z":
                found.append((stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()[:100])
    return found


@pytest.mark.parametrize("executor", [["--jobs", "2"], ["--executor", "ray", "--jobs", "2"]], ids=["jobs", "ray"])
def test_ctrl_c_keeps_the_finished_episodes_and_writes_no_report(folder, executor):
    if "ray" in executor:
        pytest.importorskip("ray")
    name = f"stopped-{executor[1]}"
    args = [btuf_executable(), "sweep", "pick_inspect_place.toml", "--scene", "pick_place_obstacle",
            "--episodes", "20", "-o", f"{name}.json", *executor]
    proc = subprocess.Popen(args, cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    results = folder / f"{name}.results.jsonl"
    deadline = time.monotonic() + 90
    try:
        while time.monotonic() < deadline and not (results.exists() and results.read_bytes().count(b"\n") >= 2):
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group
        out, err = proc.communicate(timeout=60)
        gone = time.monotonic() + 5  # no worker, no Ray process is left behind
        while living(proc.pid) and time.monotonic() < gone:
            time.sleep(0.1)
        assert living(proc.pid) == []
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    done = results.read_bytes().count(b"\n") - 1
    assert 1 <= done < 20 and f"interrupted: {done} of 20 episodes are in" in err and "--resume" in err
    for line in err.splitlines():  # btuf's summary and how to go on: no traceback, no Ray log
        assert line.startswith(("pick_inspect_place.toml: ", "  most common failure", "btuf: interrupted: ")), err
    assert out == "" and not (folder / f"{name}.json").exists()
