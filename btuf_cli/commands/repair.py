"""The `repair` command: btuf tries its own advice in simulation and keeps what works.

A thin adapter: it checks the options (those of `sweep`, and its own), makes the edits
(each candidate with btuf's own edit command, in this process, on a scratch copy in a
private folder; a kept one with the same command on the tree, through the write
protocol, its history entry marked as made by repair) and hands the rest to
btuf_cli/repair. No file of the user's is touched while it searches.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import time
from pathlib import Path
from typing import List, Optional

import typer

from btuf_cli.commands.base import TreeArg, command, print_json, state, tell
from btuf_cli.commands.sweep import ADDRESS, DISTURB, EXECUTOR, MAX_TICKS, SCENE, SIMULATOR, TIMEOUT, VARY
from btuf_cli.errors import BtufError
from btuf_cli.text import say


@command("repair")
def repair_cmd(
    tree: Path = TreeArg,
    scene: Optional[str] = SCENE,
    simulator: str = SIMULATOR,
    episodes: int = typer.Option(10, "--episodes", help="Episodes each tree is measured on: seeds SEED…SEED+N-1."),
    seed: int = typer.Option(0, "--seed", help="The first episode's seed (fresh seeds follow the search's)."),
    vary: Optional[List[str]] = VARY,
    disturb: Optional[List[str]] = DISTURB,
    repeat: int = typer.Option(1, "--repeat", help="An episode is N consecutive runs in one world."),
    target: float = typer.Option(0.95, "--target", help="Stop once the goal rate reaches this (0 to 1)."),
    budget: int = typer.Option(5, "--budget", help="Keep at most this many edits."),
    jobs: int = typer.Option(1, "--jobs", "-j", help="Worker processes (or Ray tasks at once); same edits as --jobs 1."),
    executor: str = EXECUTOR,
    address: Optional[str] = ADDRESS,
    max_ticks: Optional[int] = MAX_TICKS,
    timeout: float = TIMEOUT,
    ask: bool = typer.Option(False, "--ask", help="Show each edit to keep and apply it only on 'y'."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Search, print the edits it would keep, change nothing."),
    as_json: bool = typer.Option(False, "--json", help="The report as one JSON object on stdout."),
):
    """Measure the tree's goal rate over seeded episodes, try btuf's own suggested edits on
    scratch copies, and keep each that raises it (also on fresh seeds), until the target."""
    import gc

    gc.enable()
    from btuf_cli.commands.base import simulator_output_to_stderr
    from btuf_cli.commands.run import _capped_jobs
    from btuf_cli.commands.sweep import check_options, episodes_world
    from btuf_cli.document import store
    from btuf_cli.repair import report as reports
    from btuf_cli.repair import search
    from btuf_cli.repair.evaluate import Evaluator
    from btuf_cli.running import compile as compiler
    from btuf_cli.running.episodes import Spec
    from btuf_cli.running.tally import LISTED, MOST
    from btuf_cli.sweeps import executor as executors

    if not 0 < target <= 1:  # also refuses nan
        raise BtufError("--target must be more than 0 and at most 1 (a goal rate)")
    if budget < 1:
        raise BtufError("--budget must be at least 1 (edits to keep)")
    if not 1 <= repeat <= LISTED:
        raise BtufError(f"--repeat must be at least 1 and at most {LISTED}")
    if ask and dry_run:
        raise BtufError("--ask and --dry-run cannot be combined (a dry run applies nothing)")
    check_options(episodes, jobs, executor, address, max_ticks, timeout)
    if seed > MOST - episodes * (budget + 1):  # the search's seeds and a fresh block for each kept edit
        raise BtufError(f"--seed must leave room for {budget + 1} blocks of {episodes} seeds below {MOST} (2**63-1)")
    where = str(tree)
    text = store.read_text(tree)
    document = store.loads(text, where)
    if not dry_run:  # said now, not after the search
        store.refuse_read_only(store.target(tree), tree, "repair it")
    registry, scene_name, scene_path, variation = episodes_world(simulator, scene, vary, None, disturb)
    compiler.plan(document, registry, simulator)  # unknown leaves: exit 2 now

    base = Spec(tree_text=text, tree_where=where, simulator=simulator, scene=scene_path, repeat=repeat,
                max_ticks=max_ticks, timeout=timeout, no_plugins=state["no_plugins"], debug=state["debug"])
    workers = _capped_jobs(jobs, episodes) if executor == "local" else jobs
    address = executors.ray_address(address) if executor == "ray" else None
    edits = _Edits(tree, text, registry, simulator, scene_name, dry_run, ask)
    start = time.perf_counter()
    with simulator_output_to_stderr(), edits, \
            Evaluator(base, lambda s: variation.overrides(s, {}), edits.has_goal, workers, executor, address) as evaluator:
        hooks = search.Hooks(evaluator.score, edits.gather, edits.make, edits.keep, tell)
        outcome = search.repair(text, hooks, seed, episodes, target, budget, lambda: evaluator.episodes)
    about = {"tree": where, "simulator": simulator, "scene": scene_name, "seed": seed, "episodes": episodes,
             "repeat": repeat, "target": target, "budget": budget, "dry_run": dry_run}
    data = reports.as_json(outcome, about, evaluator.episodes, time.perf_counter() - start)
    data["search_overhead"] = round(max(0.0, data["wall_time"] - evaluator.busy), 3)
    for line in reports.lines(data):
        say(line)
    if as_json:
        print_json(data, ensure_ascii=False)
    raise typer.Exit(0 if outcome.reached else 1)


class _Edits:
    """Candidates and edits of one repair: each tried on a scratch copy of the tree (with
    a copy of its history, so that new nodes get the ids the real edit would give), the
    kept ones made on the tree by the ordinary edit command."""

    def __init__(self, tree: Path, text: str, registry, simulator: str, scene: str | None, dry_run: bool, ask: bool):
        self.tree, self.text, self.registry, self.simulator, self.scene = tree, text, registry, simulator, scene
        self.dry_run, self.ask = dry_run, ask
        self._folder = None

    def __enter__(self):
        import tempfile

        self._folder = tempfile.TemporaryDirectory(prefix="btuf-repair-")
        self.scratch = Path(self._folder.name) / self.tree.name
        self.history = self._history()
        return self

    def __exit__(self, *exc):
        self._folder.cleanup()

    def _history(self) -> bytes:
        from btuf_cli.document import history, store

        try:
            return history.path_for(store.target(self.tree)).read_bytes()
        except OSError:
            return b""

    def has_goal(self, text: str) -> bool:
        from btuf_cli.document import store
        from btuf_cli.running.goals import has_goal

        return has_goal(store.loads(text, str(self.tree)))

    def gather(self, text: str, score) -> list:
        from btuf_cli.analysis import check
        from btuf_cli.document import store
        from btuf_cli.repair import candidates

        document = store.loads(text, str(self.tree))
        findings = check.check(document, self.registry, self.simulator, self.scene, target=str(self.tree)).findings
        fixes = [fix for finding in findings if finding.severity != "note" for fix in finding.fixes]
        notes = [fix for finding in findings if finding.severity == "note" for fix in finding.fixes]
        return candidates.gather(score.failed(), fixes, notes, document, str(self.tree), self.registry, self.simulator)

    def make(self, text: str, candidate) -> str | None:
        from btuf_cli.document import history, store

        store.write_atomic(self.scratch, text)
        history.path_for(self.scratch).write_bytes(self.history)
        code, _ = _edit(candidate.on(str(self.scratch)), picture=False)
        return store.read_text(self.scratch) if code == 0 else None

    def keep(self, step, after: str) -> str | None:
        from btuf_cli.commands.base import made_by
        from btuf_cli.document import store
        from btuf_cli.repair.report import step_json, _measures

        if self.dry_run:
            self.text = after
            return after
        if self.ask:
            say(f"btuf repair: keep `{step.candidate.command}`?")
            for line in _measures(step_json(step))[:2]:
                say(line)
            print("apply it? [y/N] ", end="", file=sys.stderr, flush=True)
            if sys.stdin.readline().strip().lower() not in ("y", "yes"):
                return None
        with made_by("repair", self.text):
            code, err = _edit(list(step.candidate.words), picture=True)
        if code == 130:
            raise KeyboardInterrupt
        if code:
            raise BtufError(err.strip().removeprefix("btuf: error: ") or f"{step.candidate.command} failed", code)
        self.text, self.history = store.read_text(self.tree), self._history()
        tell(f"btuf repair: kept {step.candidate.command}")
        return self.text


def _edit(words: list[str], picture: bool) -> tuple[int, str]:
    """Run one btuf edit in this process: (exit code, what it wrote on stderr). Its ids on
    stdout are dropped (stdout carries only --json); ``picture=False`` draws no BTUF_RENDER
    picture (a scratch copy's)."""
    from btuf_cli.commands.base import run

    flags = (["--debug"] if state["debug"] else []) + (["--no-plugins"] if state["no_plugins"] else [])
    saved = os.environ.pop("BTUF_RENDER", None) if not picture else None
    err = io.StringIO()
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = run([*flags, *words])
    finally:
        if saved is not None:
            os.environ["BTUF_RENDER"] = saved
    return code, err.getvalue()
