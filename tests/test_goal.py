"""A run's SUCCESS says whether the goal holds: the final goal check, --require-goal and the
tree's require-goal setting, goal_rate, promise checks of succeeding skills (broken_promises),
the trace, render --trace and stats. Null world: the built-in leaves, and the test plugin
``null_promises`` whose skills keep or break what they declare."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

import null_promises
from btuf_cli.document import edits, store
from btuf_cli.running import goals
from btuf_cli.running import compile as compiler
from btuf_cli.cli import app
from btuf_cli.running.episodes import Spec, episode
from btuf_cli.plugins.registry import load_registry
from btuf_testing import btuf_executable, make_dist

runner = CliRunner()
NULL = ("--simulator", "null")


def btuf(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def registry():
    return load_registry(no_plugins=True, extra=[("null_promises", null_promises)])


def guided(conditions=(), actions=()):
    """A guided tree: conditions and actions by name, or (name, params)."""
    tree = edits.new_guided("t")
    for kind, items in (("condition", conditions), ("action", actions)):
        for item in items:
            name, params = item if isinstance(item, tuple) else (item, {})
            tree, _ = edits.add_leaf(tree, kind, name, params)
    return tree


def run(registry, tree, live=None, **options) -> dict:
    """One episode of ``tree`` in the null world, as `btuf run` runs it."""
    from btuf_cli.plugins.builtin_behaviours import NullWorld

    spec = Spec(store.dumps(tree), "t.toml", "null", None, trace=True, **options)
    return episode(spec, 0, registry, NullWorld(), compiler.plan(tree, registry, "null"), live)


# --- the final goal check ---------------------------------------------------------


def test_a_success_that_did_not_achieve_the_goal_says_so(registry):
    data = run(registry, guided(["Done"], ["Pretend"]))
    assert data["result"] == "SUCCESS"  # the tree's own semantics stay: F0 trusts its actions
    assert data["goal"] == {"c1": False} and data["goal_met"] is False
    assert data["failed_node"] == "c1" and "Done? does not hold after the run" in data["reason"]
    # Like a failed goal: the skills that achieve it, as commands. Pretend is there already.
    assert data["suggestions"] == ["btuf add-action t.toml Do"]


def test_a_goal_that_holds(registry):
    data = run(registry, guided(["Done"], ["Do"]))
    assert data["goal"] == {"c1": True} and data["goal_met"] is True
    assert data["failed_node"] is None and data["suggestions"] == [] and data["broken_promises"] == []


def test_a_failed_run_has_no_goal_check(registry):
    data = run(registry, guided(["Done"], [("Wait", {"result": "FAILURE"})]))
    assert data["result"] == "FAILURE" and data["goal"] is None and data["goal_met"] is None
    assert data["failed_node"] == "a1"


def test_a_goal_of_two_conditions_is_met_when_one_holds(registry):
    # F0 is a fallback: a second run would succeed at its first tick.
    data = run(registry, guided(["FactHolds", "Done"], ["Do"]))
    assert data["goal"] == {"c1": False, "c2": True} and data["goal_met"] is True


def test_a_chained_sub_goal_undone_by_a_declared_violation_still_counts(registry):
    tree = guided(["FactHolds"], [("SetFact", {"fact": "done"})])
    tree, _ = edits.chain(tree, "Done", [("Do", {})], at=0)  # bc1: Done? ← Do, then SetFact
    forgetful, _ = edits.add_leaf(tree, "action", "Forget")  # Forget declares it violates Done
    data = run(registry, forgetful)
    assert data["goal"] == {"c1": True, "c2": False}
    assert data["goal_undone"] == {"c2": "a3"} and data["goal_met"] is True

    # Undone by a skill that declares nothing (SetFact): the sub-goal counts as unmet.
    sneaky, _ = edits.add_leaf(tree, "action", "SetFact", {"fact": "Done", "value": False, "ticks": 0})
    data = run(registry, sneaky)
    assert data["goal"] == {"c1": True, "c2": False} and data["goal_undone"] == {}
    assert data["goal_met"] is False and data["failed_node"] == "c2"
    # The skills that achieve it, but for Do, which bc1 has already; into the branch.
    assert data["suggestions"] == ["btuf add-action t.toml Pretend --in bc1"]


def test_a_goal_undone_after_it_held_is_unmet_even_when_declared(registry):
    from dataclasses import replace

    from btuf_cli.document.model import Node

    # Do makes Done hold; the reactive F0 then succeeds on c1 and pre-empts Wait; Forget,
    # put between F0 and the idle Idler, undoes it. The guided goal is never excused.
    tree = guided(["Done"], ["Do", ("Wait", {"ticks": 3})])
    s0 = tree.nodes["S0"]
    tree = tree.with_nodes({"S0": replace(s0, children=("F0", "a9", "I1")), "a9": Node("a9", "action", "Forget")})
    data = run(registry, tree)
    assert data["result"] == "SUCCESS" and data["goal"] == {"c1": False} and data["goal_met"] is False
    assert data["goal_undone"] == {}
    assert data["reason"] == "Done? does not hold after the run (Done does not hold); a9 Forget ran after F0 " \
                             "succeeded and undoes Done"


def test_goal_fallbacks_are_the_guided_goal_and_every_chained_branch():
    tree = guided(["FactHolds"], ["Wait"])
    tree, _ = edits.chain(tree, "Done", [("Do", {})])
    assert goals.goal_fallbacks(tree) == [("F0", ["c1"]), ("bc1", ["c2"])]
    assert not goals.has_goal(guided([], ["Wait"])) and not goals.has_goal(edits.new_free("f"))


def test_the_check_can_be_switched_off(registry):
    data = run(registry, guided(["Done"], ["Pretend"]), check_goal=False, check_promises=False)
    assert data["goal"] is None and data["goal_met"] is None and data["broken_promises"] == []
    assert data["failed_node"] is None


def test_the_trace_ends_with_the_goal_check(registry):
    data = run(registry, guided(["Done"], ["Pretend"]))
    last = data["trace"][-1]
    assert last == {"tick": data["ticks"], "time": last["time"], "node": "c1", "old": "FAILURE", "new": "FAILURE",
                    "message": "Done does not hold", "check": "goal"}
    assert all("check" not in line for line in data["trace"][:-1])


# --- promise checks ---------------------------------------------------------------


def test_a_skill_that_succeeds_without_doing_what_it_declares_is_a_broken_promise(registry):
    data = run(registry, guided([], ["Do", "Pretend", "Forget", "Pretend", "Clear", "PretendClear", "Do",
                                     "PretendClear"]))
    assert data["result"] == "SUCCESS" and data["errors"] == []
    broken = data["broken_promises"]
    # a2 Pretend after Do: Done holds anyway, nothing broken; a4 Pretend after Forget: broken.
    # a6 PretendClear after Clear: !Done holds; a8 PretendClear after Do: broken.
    assert [(b["node"], b["skill"], b["fact"]) for b in broken] == [("a4", "Pretend", "Done"),
                                                                     ("a8", "PretendClear", "!Done")]
    assert broken[0]["message"] == "Pretend succeeded, but Done? does not hold (Done does not hold)"
    assert broken[1]["message"] == "PretendClear succeeded, but Done? holds (Done holds)"
    assert broken[0]["tick"] == 1


def test_promise_checks_can_be_switched_off(registry):
    assert run(registry, guided([], ["Pretend"]), check_promises=False)["broken_promises"] == []
    assert len(run(registry, guided([], ["Pretend"]))["broken_promises"]) == 1


def test_a_broken_promise_through_the_installed_btuf(tmp_path):
    """The test plugin installed as a distribution: `btuf run` reports the broken promise."""
    site = tmp_path / "site"
    site.mkdir()
    make_dist(site, "null_promises", Path(null_promises.__file__).read_text(encoding="utf-8"))
    env = dict(os.environ, PYTHONPATH=str(site))

    def cli(*args):
        return subprocess.run([btuf_executable(), *map(str, args)], cwd=tmp_path, capture_output=True, text=True,
                              env=env)

    for args in (("new", "t.toml"), ("add-condition", "t.toml", "Done"), ("add-action", "t.toml", "Pretend")):
        assert cli(*args).returncode == 0
    proc = cli("run", "t.toml", *NULL, "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["broken_promises"] == [{"node": "a1", "skill": "Pretend", "fact": "Done", "tick": 1,
                                        "message": "Pretend succeeded, but Done? does not hold (Done does not hold)"}]
    assert "SUCCESS, but the goal Done? does not hold" in proc.stderr
    assert "broken promise in a1 at tick 1: Pretend succeeded, but Done? does not hold" in proc.stderr
    assert "btuf add-action t.toml Do" in proc.stderr
    quiet = cli("run", "t.toml", *NULL, "--json", "--no-check-promises", "--require-goal")
    assert quiet.returncode == 1 and json.loads(quiet.stdout)["broken_promises"] == []


# --- the command line: --require-goal, the setting, episodes, stats -----------------


def make_tree(tmp_path, fact="done", set_fact="other", name="t.toml"):
    """Goal FactHolds(fact); the action sets ``set_fact`` (the goal holds when they match)."""
    path = tmp_path / name
    for args in (("new", path), ("add-condition", path, "FactHolds", "-p", f"fact={fact}"),
                 ("add-action", path, "SetFact", "-p", f"fact={set_fact}")):
        assert btuf(*args).exit_code == 0
    return path


def test_require_goal_turns_an_unmet_goal_into_exit_1(tmp_path):
    tree = make_tree(tmp_path)
    plain = btuf("run", tree, *NULL, "--json")
    assert plain.exit_code == 0 and "SUCCESS, but the goal FactHolds? does not hold" in plain.stderr
    data = json.loads(plain.stdout)
    assert data["result"] == "SUCCESS" and data["goal"] == {"c1": False} and data["goal_met"] is False
    required = btuf("run", tree, *NULL, "--json", "--require-goal")
    assert required.exit_code == 1 and json.loads(required.stdout)["goal_required"] is True
    assert "the goal is required (--require-goal): exit 1" in required.stderr


def test_require_goal_passes_when_the_goal_holds(tmp_path):
    tree = make_tree(tmp_path, set_fact="done")
    result = btuf("run", tree, *NULL, "--require-goal", "--json")
    assert result.exit_code == 0 and json.loads(result.stdout)["goal_met"] is True
    assert result.stderr.startswith("SUCCESS (")


def test_the_tree_file_setting(tmp_path):
    tree = make_tree(tmp_path)
    before = tree.read_bytes()
    assert btuf("set", tree, "require-goal", "true").exit_code == 0
    assert b"require_goal = true\n" in tree.read_bytes()
    assert json.loads(btuf("show", tree, "--json").stdout)["require_goal"] is True
    assert "require-goal" in btuf("show", tree).stdout
    result = btuf("run", tree, *NULL)
    assert result.exit_code == 1 and "the tree's require-goal setting" in result.stderr
    assert btuf("run", tree, *NULL, "--no-require-goal").exit_code == 0  # the command line wins
    assert btuf("set", tree, "require-goal", "off").exit_code == 0
    assert tree.read_bytes() == before  # off is the file without the key
    assert btuf("run", tree, *NULL).exit_code == 0


def test_setting_is_an_undoable_edit_and_a_repeated_one_changes_nothing(tmp_path):
    tree = make_tree(tmp_path)
    before = tree.read_bytes()
    assert btuf("set", tree, "require-goal", "on").exit_code == 0
    edits_before = json.loads(btuf("stats", tree, "--json").stdout)["ac"]
    assert btuf("set", tree, "require-goal", "yes").exit_code == 0  # already on: no edit recorded
    assert json.loads(btuf("stats", tree, "--json").stdout)["ac"] == edits_before
    assert btuf("log", tree).stdout.endswith(f"edit\tbtuf set {tree} require-goal on\n")
    assert btuf("undo", tree).exit_code == 0 and tree.read_bytes() == before


@pytest.mark.parametrize("args, message", [
    (("require-goal", "maybe"), "give true or false, not 'maybe'"),
    (("goal", "on"), "set goal on: expected key=value, or a setting of the tree (require-goal) and true or false"),
])
def test_bad_settings_are_one_line_and_change_nothing(tmp_path, args, message):
    tree = make_tree(tmp_path)
    before = tree.read_bytes()
    result = btuf("set", tree, *args)
    assert result.exit_code == 2 and message in result.stderr and result.stderr.count("\n") == 1
    assert tree.read_bytes() == before


def test_require_goal_needs_a_goal_condition(tmp_path):
    path = tmp_path / "t.toml"
    assert btuf("new", path).exit_code == 0 and btuf("add-action", path, "Wait").exit_code == 0
    before = path.read_bytes()
    result = btuf("run", path, *NULL, "--require-goal")
    assert result.exit_code == 2 and "needs a goal condition" in result.stderr and result.stderr.count("\n") == 1
    assert path.read_bytes() == before
    plain = btuf("run", path, *NULL, "--json")  # without it: SUCCESS, and nothing to check
    assert plain.exit_code == 0 and json.loads(plain.stdout)["goal"] == {}
    assert "no goal condition" in plain.stderr


def test_episodes_count_the_goals_apart(tmp_path):
    tree = make_tree(tmp_path)
    result = btuf("run", tree, *NULL, "--episodes", "3", "--json")
    data = json.loads(result.stdout)
    assert result.exit_code == 0 and data["success_rate"] == 1.0 and data["goal_rate"] == 0.0
    assert data["goals"] == 0 and data["goal_met"] is False and data["failed_node"] == "c1"
    assert "3 of 3 episodes succeeded, the goal held in 0" in result.stderr
    assert btuf("run", tree, *NULL, "--episodes", "3", "--require-goal").exit_code == 1


def test_episode_summary_counts_mixed_goals():
    from btuf_cli.commands.run import _summary as summarised
    from btuf_cli.running.tally import RunTally

    def _summary(runs, *args, **kwargs):
        tally = RunTally()
        for index, data in enumerate(runs):
            tally.add(index, data)
        return summarised(tally, *args, **kwargs)

    def episode_data(seed, result, met):
        return {"seed": seed, "result": result, "ticks": 1, "sim_time": 0.1, "wall_time": 0.0, "goal_met": met,
                "failed_node": None if met else "c1", "reason": None if met else "why", "suggestions": [],
                "hints": [], "broken_promises": [{"node": "a1"}] if seed == 2 else []}

    runs = [episode_data(0, "SUCCESS", True), episode_data(1, "SUCCESS", False), episode_data(2, "SUCCESS", True)]
    summary = _summary(runs, 3, 1, 0.5, has_goal=True)
    assert (summary["success_rate"], summary["goals"], summary["goal_rate"]) == (1.0, 2, round(2 / 3, 6))
    assert summary["goal_met"] is False and summary["reason"] == "seed 1: why"
    assert summary["broken_promises"] == [{"seed": 2, "node": "a1"}]
    failed = _summary([episode_data(0, "FAILURE", None), runs[0]], 2, 1, 0.5, has_goal=True)
    assert failed["goal_met"] is None and failed["goal_rate"] == 0.5
    assert _summary(runs, 3, 1, 0.5, has_goal=False)["goal_rate"] is None


def test_repeat_checks_the_goal_after_every_run(tmp_path):
    tree = make_tree(tmp_path, set_fact="done")
    data = json.loads(btuf("run", tree, *NULL, "--repeat", "2", "--json").stdout)
    assert [r["goal"] for r in data["runs"]] == [{"c1": True}, {"c1": True}]
    assert data["goal_met"] is True and data["goals"] == 2


def test_stats_and_log_count_runs_whose_goal_held(tmp_path):
    tree = make_tree(tmp_path)
    btuf("run", tree, *NULL)
    tree_ok = make_tree(tmp_path, set_fact="done", name="ok.toml")
    btuf("run", tree_ok, *NULL)
    btuf("run", tree_ok, *NULL, "--episodes", "2")
    stats = json.loads(btuf("stats", tree_ok, "--json").stdout)
    assert stats["rc"] == 2 and stats["goal_held"] == 2
    assert "goal-held 2" in btuf("stats", tree_ok).stdout
    assert json.loads(btuf("stats", tree, "--json").stdout)["goal_held"] == 0
    assert "run\tSUCCESS, goal not held" in btuf("log", tree).stdout


def test_stats_per_scene_counts_only_that_scenes_runs(tmp_path):
    """The thesis's RC counts the runs that solved one task: `stats --scene` separates a tree's
    runs on the obstacle scene from those on the clear one; a --repeat run is one run."""
    from btuf_cli.document import store
    from btuf_cli.document.metrics import metrics

    tree = store.load(make_tree(tmp_path))
    runs = [{"op": "run", "scene": "clear", "goal_met": True}, {"op": "run", "scene": "obstacle", "goal_met": False},
            {"op": "run", "scene": "obstacle", "goal_met": True}, {"op": "edit"}]
    assert (metrics(tree, runs)["rc"], metrics(tree, runs)["goal_held"]) == (3, 2)
    assert (metrics(tree, runs, "obstacle")["rc"], metrics(tree, runs, "obstacle")["goal_held"]) == (2, 1)
    assert metrics(tree, runs, "elsewhere")["rc"] == 0
    path = make_tree(tmp_path, set_fact="done", name="repeat.toml")
    btuf("run", path, *NULL, "--repeat", "2")
    assert json.loads(btuf("stats", path, "--json").stdout)["rc"] == 1
    assert json.loads(btuf("stats", path, "--json", "--scene", "pick_place").stdout)["rc"] == 0


def test_render_trace_shows_the_goal_check(tmp_path):
    tree = make_tree(tmp_path)
    trace = tmp_path / "run.jsonl"
    assert btuf("run", tree, *NULL, "--trace", trace).exit_code == 0
    dot = btuf("render", tree, "--trace", trace).stdout
    c1 = next(line for line in dot.splitlines() if line.strip().startswith('"c1" ['))
    assert "peripheries=2" in c1 and "goal check after the run" in c1 and "#ef9a9a" in c1  # red: does not hold
    assert "goal check: c1 does not hold" in dot
    a1 = next(line for line in dot.splitlines() if line.strip().startswith('"a1" ['))
    assert "peripheries" not in a1


def test_the_benchmark_runs_its_pairs_in_lock_step(registry):
    """bench/bench_goal.py: two episodes tick in turn, each with its own blackboard, and end
    exactly as they do on their own."""
    import importlib.util

    from py_trees.blackboard import Blackboard

    spec = importlib.util.spec_from_file_location("bench_goal", Path(__file__).parent.parent / "bench" / "bench_goal.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    tree = guided(["Done"], [("Wait", {"ticks": 3}), "Do"])
    alone = run(registry, tree)
    lock, order, boards = bench.LockStep(), [], []

    def job(side):
        def go(view):
            handover = view.tick

            def tick(number, final=False):
                Blackboard.set(f"/side{side}", number)
                boards.append(sorted(Blackboard.storage))
                order.append(side)
                handover(number, final)

            view.tick = tick
            return run(registry, tree, live=view, check_goal=side == 0, check_promises=side == 0)

        return go

    on, off = lock.run([job(0), job(1)])
    assert order == [0, 1] * (alone["ticks"] + 1)  # every tick and the final picture, in turn
    assert all(board in (["/side0"], ["/side1"]) for board in boards)  # each side its own blackboard
    assert on["trace"] == alone["trace"] and on["goal_met"] is True and off["goal"] is None
    assert off["ticks"] == alone["ticks"] and min(lock.seconds) > 0
