"""btuf repair: candidate edits gathered and deduplicated, the search's decision rule on
made-up scores (no physics), and the command in the null world: bad input, the history
marker, undo, RC, --dry-run, --ask, the check's no-goal fix under --repeat."""

from __future__ import annotations

import io
import json
import random

import pytest

import fact_world
from btuf_cli.document import edits, history, store
from btuf_cli.repair import candidates, search
from btuf_cli.repair.candidates import Candidate
from btuf_cli.repair.evaluate import Evaluator, Score, counts
from btuf_cli.running.episodes import Spec
from btuf_testing import run_btuf


# --- candidates -----------------------------------------------------------------------


def test_only_edits_of_the_tree_itself_are_candidates():
    parse = candidates.parse
    assert parse("btuf add-action t.toml FetchKey --at 0", "t.toml", "run").words == (
        "add-action", "t.toml", "FetchKey", "--at", "0")
    assert parse("btuf --debug run t.toml --simulator null --seed 3", "t.toml", "run") is None
    assert parse("btuf run t.toml --max-ticks N", "t.toml", "run") is None
    assert parse("btuf add-action other.toml FetchKey", "t.toml", "run") is None
    assert parse("btuf skills", "t.toml", "run") is None
    assert parse("btuf add-action t.toml FetchKey --render t.png", "t.toml", "run") is None  # writes a file
    assert parse("btuf add-action 't.toml", "t.toml", "run") is None  # unbalanced quote
    # shlex words, never a shell: what looks like a command substitution is one word
    odd = parse("btuf add-action 'my tree.toml' '$(touch x)'", "my tree.toml", "run")
    assert odd.words == ("add-action", "my tree.toml", "$(touch x)")
    assert odd.command == "btuf add-action 'my tree.toml' '$(touch x)'"
    assert odd.on("/scratch/t.toml") == ["add-action", "/scratch/t.toml", "$(touch x)"]


def _registry():
    from btuf_cli.plugins.registry import load_registry

    return load_registry(no_plugins=True, extra=[("facts", fact_world)])


def _guided(*skills, goals=(), params=None):
    tree = edits.new_guided("t")
    for goal in goals:
        tree, _ = edits.add_leaf(tree, "condition", goal)
    for skill in skills:
        tree, _ = edits.add_leaf(tree, "action", skill, (params or {}).get(skill, {}))
    return tree


def test_candidates_are_deduplicated_in_the_order_btuf_proposes_them():
    tree = _guided("SwitchLightOn", "UnlockDoor", goals=["LightOn"], params={"UnlockDoor": {"ticks": 3}})
    failed = [{"seed": 0, "suggestions": ["btuf add-action t.toml UnlockDoor --at 0",
                                          "btuf --debug run t.toml --simulator null --seed 0"]},
              {"seed": 1, "suggestions": ["btuf add-action t.toml UnlockDoor --at 0",
                                          "btuf chain t.toml --at 0 --condition DoorOpen --action UnlockDoor"]}]
    found = candidates.gather(failed, ["btuf move t.toml a2 --at 0"], ["btuf add-action t.toml FetchKey --at 0"],
                              tree, "t.toml", _registry(), "null")
    assert [(c.command, c.source) for c in found] == [
        ("btuf move t.toml a2 --at 0", "check"),  # the check's errors and warnings first
        ("btuf add-action t.toml UnlockDoor --at 0", "run"),  # suggested twice, tried once
        ("btuf chain t.toml --at 0 --condition DoorOpen --action UnlockDoor", "run"),
        ("btuf add-action t.toml FetchKey --at 0", "check"),  # a note's fix after what the runs showed
        ("btuf replace t.toml a1 UnlockDoor", "implied"),  # the wrong skill where UnlockDoor belongs
        ("btuf replace t.toml a1 FetchKey", "implied"),
        ("btuf set t.toml a2 --unset ticks", "implied"),  # a parameter off its default
    ]


def test_an_earlier_copy_of_a_suggested_skill_is_moved_rather_than_only_added():
    tree = _guided("FetchKey", "Rest", "UnlockDoor", goals=["DoorOpen"])
    found = candidates.gather([{"seed": 0, "suggestions": ["btuf add-action t.toml FetchKey --at 2"]}], [], [],
                              tree, "t.toml", _registry(), "null")
    assert [c.command for c in found] == ["btuf add-action t.toml FetchKey --at 2",
                                          "btuf replace t.toml a3 FetchKey", "btuf move t.toml a1 --at 1"]


# --- the decision rule, on made-up episodes -----------------------------------------------


class Fake:
    """Trees are names; ``rates[name]`` is the set of seeds on which it succeeds. Records
    every episode it is asked for."""

    def __init__(self, good: dict, proposals: dict, shuffle: int | None = None):
        self.good, self.proposals, self.asked, self.kept = good, proposals, [], []
        self.shuffle = shuffle

    def score(self, text, seeds, beat=None):
        order = list(seeds)
        if self.shuffle is not None:  # results in another order, as workers may return them
            random.Random(self.shuffle).shuffle(order)
        score = Score(len(seeds))
        for seed in order:
            if score.hopeless(beat):
                break
            self.asked.append((text, seed))
            score.results[seed] = {"seed": seed, "ok": seed in self.good.get(text, ()), "suggestions": []}
        score.stopped = len(score.results) < score.planned
        return score

    def gather(self, text, score):
        return [Candidate(("edit", "t.toml", name), "run") for name in self.proposals.get(text, [])]

    def make(self, text, candidate):
        return None if candidate.words[2] == "refused" else candidate.words[2]

    def keep(self, step, text):
        self.kept.append(step.candidate.words[2])
        return text

    def hooks(self):
        return search.Hooks(self.score, self.gather, self.make, self.keep)


def every(*residues: int) -> set:
    """The seeds whose last digit is one of ``residues``: as good on fresh seeds as on the search's."""
    return {seed for seed in range(100) if seed % 10 in residues}


ALL = every(*range(10))


def test_the_best_candidate_is_kept_and_ties_go_to_the_first_proposed():
    fake = Fake({"a": every(0, 1), "b": every(0, 1, 2, 3), "c": every(0, 1, 2, 3), "d": ALL},
                {"t": ["refused", "a", "b", "c"], "b": ["d"]})
    outcome = search.repair("t", fake.hooks(), 0, 10, 0.95, 5)
    assert fake.kept == ["b", "d"] and outcome.reached and outcome.stop == "target"
    assert [s.after.successes for s in outcome.steps] == [4, 10]
    assert outcome.start.successes == 0 and outcome.final.successes == 10


def test_a_candidate_stops_once_it_cannot_beat_the_best():
    fake = Fake({"a": ALL - every(0), "b": every(5)}, {"t": ["a", "b"]})
    search.repair("t", fake.hooks(), 0, 10, 0.95, 1)
    # b fails at seed 0: its nine other episodes could at best tie a's nine
    assert [s for text, s in fake.asked if text == "b"] == [0]


def test_the_same_edits_whatever_order_the_episodes_come_back_in():
    good = {"a": {1, 2, 3, 11, 12}, "b": {1, 2, 3, 4, 11, 12, 13}, "c": {0, 1, 2, 3, 4, 5, 10, 11, 12, 13, 14},
            "d": ALL}  # c: 6 of the search's 10, 5 of the fresh
    proposals = {"t": ["a", "b", "c"], "c": ["d"]}
    runs = []
    for shuffle in (None, 1, 2, 3):
        fake = Fake(good, proposals, shuffle)
        outcome = search.repair("t", fake.hooks(), 0, 10, 0.95, 5)
        runs.append((fake.kept, [(s.after.successes, s.fresh_after.successes) for s in outcome.steps], outcome.stop))
    assert runs[0] == (["c", "d"], [(6, 5), (10, 10)], "target")
    assert all(run == runs[0] for run in runs)


def test_a_candidate_that_does_not_hold_on_fresh_seeds_is_not_kept():
    fake = Fake({"a": set(range(10))}, {"t": ["a"]})  # good on seeds 0-9 only: chosen on them
    outcome = search.repair("t", fake.hooks(), 0, 10, 0.95, 5)
    assert fake.kept == [] and outcome.stop == "fresh-seeds" and not outcome.reached
    assert outcome.refused.fresh_before.successes == outcome.refused.fresh_after.successes == 0
    assert fake.kept == [] and len(outcome.refused.fresh_after.results) == 10


def test_the_budget_and_a_candidate_that_raises_nothing_end_the_search():
    fake = Fake({"a": every(0), "b": every(0, 1), "c": every(0, 1, 2)}, {"t": ["a"], "a": ["b"], "b": ["c"]})
    outcome = search.repair("t", fake.hooks(), 0, 10, 0.95, 2)
    assert fake.kept == ["a", "b"] and outcome.stop == "budget"
    fake = Fake({"a": set()}, {"t": ["a"]})
    assert search.repair("t", fake.hooks(), 0, 10, 0.95, 2).stop == "no-candidate"


def test_fresh_seeds_are_disjoint_blocks():
    blocks = [set(search.seeds(7, 10, k)) for k in range(4)]
    assert sorted(min(b) for b in blocks) == [7, 17, 27, 37]
    assert not set.intersection(*blocks[:2]) and len(set.union(*blocks)) == 40


def test_an_episode_of_consecutive_runs_counts_only_when_the_later_ones_find_the_job_done():
    ok = {"result": "SUCCESS", "goal_met": True, "runs": [{"ticks": 40}, {"ticks": 1}]}
    assert counts(ok, has_goal=True)
    assert not counts({**ok, "goal_met": None}, has_goal=True)
    assert counts({**ok, "goal_met": None}, has_goal=False)
    assert not counts({**ok, "runs": [{"ticks": 40}, {"ticks": 40}]}, has_goal=False)  # it did the job again
    assert not counts({**ok, "result": "FAILURE"}, has_goal=False)


def test_results_are_taken_by_seed_whatever_order_workers_return_them():
    class Backwards:
        def results(self, spec, tasks, hopeless):
            for seed, _, _ in reversed(tasks):
                if hopeless():
                    return
                yield {"seed": seed, "result": "SUCCESS" if seed < 3 else "FAILURE", "goal_met": seed < 3}

    evaluator = Evaluator(Spec("", "t.toml", "null", None), lambda seed: None, lambda text: True)
    evaluator._backend = Backwards()
    score = evaluator.score("text", list(range(10)), beat=3)  # seven failures: three more could only tie
    assert score.stopped and sorted(score.results) == [3, 4, 5, 6, 7, 8, 9] and score.successes == 0
    score = evaluator.score("text", list(range(10)))
    assert score.successes == 3 and [r["seed"] for r in score.failed()] == list(range(3, 10))


# --- the command, in the null world ------------------------------------------------------


@pytest.fixture
def facts(monkeypatch):
    from btuf_cli.plugins import registry as plugins

    monkeypatch.setattr(plugins, "BUILTIN_PLUGINS", plugins.BUILTIN_PLUGINS + (("facts", "fact_world"),))


def _files(folder) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and not p.name.endswith(".lock")}


@pytest.fixture
def broken(tmp_path, facts):
    """The door is locked and nothing fetches the key."""
    path = tmp_path / "t.toml"
    for argv in (["new", path], ["add-condition", path, "DoorOpen"], ["add-action", path, "UnlockDoor"]):
        assert run_btuf(*argv)[0] == 0
    return path


NULL = ("--simulator", "null", "--episodes", "3")


def test_repair_keeps_one_edit_marked_in_the_log_and_undo_takes_it_back(broken):
    before = broken.read_bytes()
    code, out, err = run_btuf("repair", broken, *NULL, "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["reached"] and report["kept"] == 1
    assert report["before"]["goal_rate"] == 0 and report["after"]["goal_rate"] == 1
    step = report["steps"][0]
    assert step["command"] == f"btuf add-action {broken} FetchKey --at 0"  # the check's fix, tried first
    assert step["fresh_seeds"] == [3, 5] and step["fresh_after"]["successes"] == 3
    assert step["after"]["ci95"][0] == pytest.approx(0.438, abs=1e-3)
    assert report["episodes_spent"] == 3 + 3 + 3 + 3
    assert err.startswith(f"btuf repair {broken}: goal rate 0% (0 of 3; 95% interval 0%–56%) -> 100%")
    last = history.entries(broken)[-1]
    assert last["by"] == "repair" and last["command"] == f"btuf add-action {broken} FetchKey --at 0"
    code, log, _ = run_btuf("log", broken)
    assert log.splitlines()[-1].split("\t")[2:] == ["edit", f"btuf add-action {broken} FetchKey --at 0",
                                                   "made by btuf repair"]
    code, stats, _ = run_btuf("stats", broken, "--json")
    assert json.loads(stats)["rc"] == 0  # its episodes are no runs of the tree
    assert run_btuf("undo", broken)[0] == 0 and broken.read_bytes() == before


def test_a_tree_at_its_target_is_left_alone(broken):
    assert run_btuf("add-action", broken, "FetchKey", "--at", "0")[0] == 0
    files = _files(broken.parent)
    code, out, err = run_btuf("repair", broken, *NULL)
    assert code == 0 and out == "" and "0 kept edits made; the target is reached" in err
    assert _files(broken.parent) == files


def test_a_tree_that_cannot_be_repaired_exits_1_unchanged(tmp_path, facts):
    path = tmp_path / "t.toml"
    for argv in (["new", path], ["add-condition", path, "ToyFound"], ["add-action", path, "TidyUp"]):
        assert run_btuf(*argv)[0] == 0
    files = _files(tmp_path)
    code, _, err = run_btuf("repair", path, *NULL, "--budget", "1")
    assert code == 1 and _files(tmp_path) == files, err


def test_dry_run_says_what_it_would_keep_and_changes_nothing(broken):
    files = _files(broken.parent)
    code, out, err = run_btuf("repair", broken, *NULL, "--dry-run", "--json")
    assert code == 0 and json.loads(out)["dry_run"] and "1 kept edit would make" in err
    assert json.loads(out)["steps"][0]["command"] == f"btuf add-action {broken} FetchKey --at 0"
    assert _files(broken.parent) == files


@pytest.mark.parametrize("answer, kept", [("y\n", 1), ("n\n", 0), ("", 0)])
def test_ask_applies_an_edit_only_on_yes(broken, monkeypatch, answer, kept):
    files = _files(broken.parent)
    monkeypatch.setattr("sys.stdin", io.StringIO(answer))
    code, out, err = run_btuf("repair", broken, *NULL, "--ask")
    assert f"btuf repair: keep `btuf add-action {broken} FetchKey --at 0`?" in err
    assert "goal rate 0% (0 of 3; 95% interval 0%–56%) -> 100%" in err and "apply it? [y/N]" in err
    assert (code, len(history.entries(broken)) - 3) == ((0, 1) if kept else (1, 0))
    if not kept:
        assert _files(broken.parent) == files and "the candidate was not applied" in err


def test_a_tree_without_goal_conditions_gets_the_checks_goal_under_repeat(tmp_path, facts):
    """The thesis's subtask 3: every consecutive run does the whole job again."""
    path = tmp_path / "t.toml"
    for argv in (["new", path], ["add-action", path, "FetchKey"], ["add-action", path, "UnlockDoor"]):
        assert run_btuf(*argv)[0] == 0
    code, out, err = run_btuf("repair", path, *NULL, "--repeat", "2", "--json")
    assert code == 0, err
    assert [s["command"] for s in json.loads(out)["steps"]] == [f"btuf add-condition {path} DoorOpen"]


def test_a_tree_changed_while_repairing_is_not_written(broken, monkeypatch):
    from btuf_cli.commands import repair

    real = repair._Edits.keep

    def changed_meanwhile(self, step, after):
        broken.write_text(broken.read_text() + "\n")  # a hand edit while it searched
        return real(self, step, after)

    monkeypatch.setattr(repair._Edits, "keep", changed_meanwhile)
    entries = history.entries(broken)
    code, _, err = run_btuf("repair", broken, *NULL)
    assert code == 2 and err == f"btuf: error: {broken} was changed while btuf repair ran; the edit was not made\n"
    assert history.entries(broken) == entries


@pytest.mark.parametrize("argv, says", [
    (["--target", "0"], "--target must be more than 0 and at most 1"),
    (["--target", "1.5"], "--target must be more than 0 and at most 1"),
    (["--target", "nan"], "--target must be more than 0 and at most 1"),
    (["--budget", "0"], "--budget must be at least 1"),
    (["--episodes", "0"], "--episodes must be at least 1"),
    (["--jobs", "0"], "--jobs must be at least 1"),
    (["--repeat", "0"], "--repeat must be at least 1"),
    (["--executor", "cloud"], "--executor must be one of local, ray"),
    (["--address", "x:1"], "--address is for --executor ray"),
    (["--timeout", "inf"], "--timeout must be a positive, finite number"),
    (["--max-ticks", "0"], "--max-ticks must be at least 1"),
    (["--seed", str(2**63 - 25)], "--seed must leave room for 6 blocks of 10 seeds"),
    (["--vary", "object.mass=1"], "cannot vary scene fields"),
    (["--ask", "--dry-run"], "--ask and --dry-run cannot be combined"),
    (["--scene", "nowhere"], "unknown scene 'nowhere'"),
])
def test_bad_input_is_one_line_and_changes_nothing(broken, argv, says):
    files = _files(broken.parent)
    code, out, err = run_btuf("repair", broken, "--simulator", "null", *argv)
    assert code == 2 and out == "" and err.startswith("btuf: error: ") and err.count("\n") == 1, err
    assert says in err
    assert _files(broken.parent) == files


def test_a_read_only_tree_is_refused_before_the_search(broken):
    broken.chmod(0o444)
    try:
        files = _files(broken.parent)
        code, _, err = run_btuf("repair", broken, *NULL)
        assert code == 2 and err == f"btuf: error: {broken} is read-only; make it writable (chmod u+w) to repair it\n"
        assert _files(broken.parent) == files
        assert run_btuf("repair", broken, *NULL, "--dry-run")[0] == 0  # a dry run writes nothing
    finally:
        broken.chmod(0o644)


def test_a_missing_tree_and_an_unknown_skill_are_bad_input(tmp_path, broken):
    code, _, err = run_btuf("repair", tmp_path / "none.toml", "--simulator", "null")
    assert code == 2 and err.count("\n") == 1
    text = broken.read_text().replace('"UnlockDoor"', '"NoSuchSkill"')
    store.write_atomic(broken, text)
    code, _, err = run_btuf("repair", broken, "--simulator", "null")
    assert code == 2 and err.count("\n") == 1 and "NoSuchSkill" in err


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_ctrl_c_while_searching_is_exit_130_with_every_byte_kept(tmp_path, btuf, jobs):
    """Interrupted while it measures (long null-world episodes), in this process or with
    workers: one line, exit 130, the tree and its history as they were, no scratch copy left."""
    import os
    import signal
    import subprocess
    import time

    from btuf_testing import btuf_executable

    path = tmp_path / "t.toml"
    for argv in (["new", path], ["add-condition", path, "FactHolds"], ["add-action", path, "Wait", "-p", "ticks=2000"],
                 ["add-action", path, "SetFact", "-p", "value=false"]):
        btuf(*argv, check=0)
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    files = _files(tmp_path)
    proc = subprocess.Popen([btuf_executable(), "repair", path, "--simulator", "null", "--episodes", "400",
                             "--jobs", jobs], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "TMPDIR": str(scratch)})
    time.sleep(3)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and out == "" and err == "btuf: interrupted\n", (proc.returncode, err)
    assert _files(tmp_path) == files and list(scratch.iterdir()) == []


def test_ask_works_in_a_session_too(broken, monkeypatch):
    monkeypatch.chdir(broken.parent)
    monkeypatch.setattr("sys.stdin", io.StringIO("repair --episodes 3 --ask\ny\nquit\n"))
    code, _out, err = run_btuf("session", broken.name, "--simulator", "null")
    assert code == 0, err
    assert f"btuf repair: keep `btuf add-action {broken.name} FetchKey --at 0`?" in err
    assert history.entries(broken)[-1].get("by") == "repair"
