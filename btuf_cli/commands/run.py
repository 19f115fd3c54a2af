"""The `run` command (registered on btuf's app): compile the tree, tick it in a simulator, report.

Only cheap modules are imported at module level; py_trees, the simulator and rich
are imported inside the command, so editing commands never pay for them.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import List, Optional

import typer

from btuf_cli.commands.base import (
    SEED_OPTION, command, given_options, print_json, simulator_output_to_stderr, state, trees_given,
)
from btuf_cli.errors import BtufError, SimulatorError
from btuf_cli.text import markup, say

DEFAULT_TIMEOUT = 600.0


@command("run")
def run_cmd(
    ctx: typer.Context,
    tree: Path = typer.Argument(..., help="The tree file (TOML); it is never changed.", metavar="TREE",
                                callback=trees_given),
    scene: Optional[str] = typer.Option(
        None, "--scene", help="A scene registered by a plugin, or a scene file (default: the simulator's first scene)."
    ),
    simulator: str = typer.Option("pybullet", "--simulator", help="The simulator (`null` dry-runs the tree's logic)."),
    seed: int = SEED_OPTION,
    gui: bool = typer.Option(False, "--gui", help="Open the simulator's window and tick at real-time speed."),
    repeat: int = typer.Option(1, "--repeat", help="Run the tree N times in the same world, without resetting it."),
    episodes: Optional[int] = typer.Option(
        None, "--episodes", help="N fresh randomized episodes (seeds SEED…SEED+N-1); prints the success rate."
    ),
    jobs: int = typer.Option(1, "--jobs", "-j", help="Run episodes in N processes (same results as --jobs 1)."),
    max_ticks: Optional[int] = typer.Option(None, "--max-ticks", help="Stop (and fail) after N ticks."),
    timeout: float = typer.Option(
        DEFAULT_TIMEOUT, "--timeout", help="Stop (and fail) after this many SIMULATED seconds."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object with the results on stdout."),
    trace: Optional[Path] = typer.Option(None, "--trace", help="Write every status change as JSON Lines to FILE."),
    snapshot: Optional[Path] = typer.Option(
        None, "--snapshot", help="Save start.png, end.png and failure.png pictures of the world in DIR."
    ),
    btlog: Optional[Path] = typer.Option(None, "--btlog", help="Write the run as a Groot2 log (FILE.btlog)."),
    require_goal: Optional[bool] = typer.Option(
        None, "--require-goal/--no-require-goal",
        help="Exit 1 when the tree succeeds but its goal does not hold "
             "(default: the tree's require-goal setting, see `btuf set`).",
    ),
    check_promises: bool = typer.Option(
        True, "--check-promises/--no-check-promises",
        help="Check what each skill declares it achieves, the moment it succeeds (on by default).",
    ),
    sim_option: Optional[List[str]] = typer.Option(
        None, "--sim-option", help="key=value for the simulator's factory (repeatable; typed like --param)."
    ),
    world: Optional[Path] = typer.Option(
        None, "--world", help="Continue in the world FILE holds (a missing FILE starts one) and save it back."
    ),
    record_demo: Optional[str] = typer.Option(
        None, "--record-demo", metavar="NODE=DEMO",
        help="Record what the action NODE did (its first run) as a demonstration file DEMO (for `btuf teach`).",
    ),
    video: Optional[Path] = typer.Option(
        None, "--video", help="Record the run as FILE.mp4 or FILE.gif (with --episodes: a folder, one video per seed)."
    ),
    fps: float = typer.Option(10.0, "--fps", help="Video frames per SIMULATED second."),
    camera: str = typer.Option("wide", "--camera", help="The simulator's camera for --video (pybullet: wide, close)."),
    vary: Optional[List[str]] = typer.Option(
        None, "--vary", help="A scene field: PATH=VALUE or PATH=LOW..HIGH (drawn per episode from its seed); repeatable."
    ),
    grid: Optional[List[str]] = typer.Option(
        None, "--grid", help="PATH=V1,V2,…: the episodes once for every value (at most two axes)."
    ),
    disturb: Optional[List[str]] = typer.Option(
        None, "--disturb", help="A disturbance during the run, e.g. object.impulse=0,0.3,0@LiftObjectFromTableWithArm."
    ),
):
    """Run the tree in a simulator until its root succeeds or fails; exit 0 on success, 1 on failure
    (or, with --require-goal, when the goal does not hold after the run)."""
    options = dict(tree=tree, scene=scene, simulator=simulator, seed=seed, gui=gui, repeat=repeat, episodes=episodes,
                   jobs=jobs, max_ticks=max_ticks, timeout=timeout, as_json=as_json, trace=trace, snapshot=snapshot,
                   btlog=btlog, require_goal=require_goal, check_promises=check_promises, sim_option=sim_option,
                   record_demo=record_demo, video=video, fps=fps, camera=camera, varied=(vary, grid, disturb))
    if world is not None and (episodes is not None or jobs > 1 or vary or grid or disturb):
        raise BtufError("--world cannot be combined with --episodes, --jobs, --vary, --grid or --disturb "
                        "(a world file holds one world)")
    _refuse_outputs(tree, scene, world, trace, snapshot, btlog, record_demo, video)
    if world is None:
        return _run(**options, world=None, given={})
    from btuf_cli.document import store

    given = given_options(ctx)
    with store.locked(store.target(world)):  # one run at a time continues a world
        return _run(**options, world=world, given=given)


def _run(tree, scene, simulator, seed, gui, repeat, episodes, jobs, max_ticks, timeout, as_json, trace, snapshot,
         btlog, require_goal, check_promises, sim_option, world, given, record_demo=None, video=None, fps=10.0,
         camera="wide", varied=(None, None, None)):
    """`run` itself; with ``world``, its lock is held and ``given`` holds the options the user set
    that the world file also says (name → value)."""
    import gc

    gc.enable()  # off for one-shot commands (__main__.py); physics runs are long and make cycles
    from btuf_cli.running import goals
    from btuf_cli.document import store
    from btuf_cli.running.episodes import Spec, make_world, resolve_scene
    from btuf_cli.plugins.registry import load_registry, warn_broken
    from btuf_cli.running.tally import LISTED, RunTally, checked_count

    if repeat < 1:
        raise BtufError("--repeat must be at least 1")
    if episodes is not None and episodes < 1:
        raise BtufError("--episodes must be at least 1")
    if episodes is not None:
        checked_count(episodes, "--episodes")
    if repeat > LISTED:  # a run reports each of its repeats
        raise BtufError(f"--repeat must be at most {LISTED} (a run lists every repeat; use --episodes for more)")
    if jobs < 1:
        raise BtufError("--jobs must be at least 1")
    if max_ticks is not None and max_ticks < 1:
        raise BtufError("--max-ticks must be at least 1")
    if not 0 < timeout < float("inf"):  # also refuses nan, which compares false with everything
        raise BtufError("--timeout must be a positive, finite number of simulated seconds")
    if episodes is not None and repeat > 1:
        raise BtufError("--repeat and --episodes cannot be combined (an episode is one fresh world)")

    if btlog is not None:
        from btuf_cli.interchange.btlog import checked_path

        checked_path(btlog)
    from btuf_cli.document.params import parse

    sim_options = parse(sim_option, "--sim-option")
    if gui and jobs > 1 and (episodes or 1) > 1:
        raise BtufError("--gui cannot be combined with --jobs (one window per process)")
    if gui and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise BtufError("--gui needs a display, and DISPLAY is not set (run without --gui, or use --snapshot DIR)")

    if snapshot is not None and snapshot.exists() and not snapshot.is_dir():
        raise BtufError(f"--snapshot {snapshot}: is a file; give a folder for the pictures")
    demo_node = demo_path = None
    if record_demo is not None:
        from btuf_cli.learning.record import parse_option

        demo_node, demo_path = parse_option(record_demo)
        if (episodes or 1) > 1:
            raise BtufError("--record-demo records one episode: leave out --episodes")
    if video is not None:
        from btuf_cli.running import video as videos

        videos.check_path(video, folder=(episodes or 1) > 1)
        if not 0 < fps <= 120:  # also refuses nan
            raise BtufError("--fps must be more than 0 and at most 120 frames per simulated second")
        videos.check_available()
    jobs = _capped_jobs(jobs, episodes or 1)
    text = store.read_text(tree)
    document = store.loads(text, str(tree))
    whole = demo_node is not None and demo_node == document.root  # the whole run: one demonstration of the task
    if demo_node is not None and not whole and (demo_node not in document.nodes
                                                or document.nodes[demo_node].kind != "action"):
        raise BtufError(f"--record-demo {demo_node}: {tree} has no action {demo_node!r}, and it is not the root "
                        f"{document.root} (see `btuf show {tree}`)")
    required = bool(document.require_goal) if require_goal is None else require_goal
    if required and not goals.has_goal(document):
        why = "--require-goal" if require_goal else "its require-goal setting"
        raise BtufError(f"{tree}: {why} needs a goal condition to check, and the tree has none "
                        f"(add one with `btuf add-condition {tree} CONDITION`)")
    saved = None
    if world is not None:
        from btuf_cli.running import world as worlds

        saved = worlds.read(world)
        worlds.refuse_read_only(world)
        if saved is not None:  # the world file says where it came from; options may only agree
            simulator, scene, seed = worlds.agree(saved, str(world), given)
    registry = load_registry(state["no_plugins"])
    warn_broken(registry)
    if simulator not in registry.entries["simulators"]:
        make_world(registry, simulator, gui, sim_options)  # raises the explained error
    scene_name, scene_path = resolve_scene(registry, simulator, scene)
    if saved is not None:
        worlds.fits(saved, str(world), simulator, scene_name, scene_path)

    from btuf_cli.sweeps import variation as variations

    variation = variations.Variation()
    if any(varied):
        variables, _ = variations.simulator_offers(registry, simulator)
        variation = variations.parse(*varied, variables, simulator)
        variations.check(variation, registry, simulator, scene_path)
        if variation.grid and repeat > 1:
            raise BtufError("--grid and --repeat cannot be combined (a grid is many fresh worlds)")
        if variation.grid and snapshot is not None:
            raise BtufError("--grid and --snapshot cannot be combined (the cells' pictures of a seed would share a folder)")

    from btuf_cli.running import compile as compiler

    plan = compiler.plan(document, registry, simulator)
    _warn_check(document, registry, simulator, scene_name, str(tree))
    cells = variation.cells() or [{}]
    count = len(cells) * (episodes or 1)
    if btlog is not None and count > LISTED:
        raise BtufError(f"--btlog holds every episode's log until the run ends: at most {LISTED} episodes "
                        "(--trace, which is written as episodes end, takes any number)")
    planned = _planned(seed, episodes or 1, cells, variation)
    spec = Spec(
        tree_text=text,
        tree_where=str(tree),
        simulator=simulator,
        scene=scene_path,
        gui=gui,
        repeat=repeat,
        max_ticks=max_ticks,
        timeout=timeout,
        trace=trace is not None or btlog is not None,
        snapshot=str(snapshot) if snapshot else None,
        snapshot_per_episode=count > 1,
        no_plugins=state["no_plugins"],
        pace=gui,
        check_promises=check_promises,
        sim_options=sim_options,
        world=None if world is None else {"where": str(world), "scene": scene_name, "doc": saved},
        record_demo=demo_node,
        video=str(video) if video is not None else None,
        video_fps=fps,
        video_camera=camera,
        run_options=_run_options(simulator, scene, repeat, max_ticks, timeout),
        debug=state["debug"],
    )
    console = None
    if sys.stderr.isatty():
        from rich.console import Console

        console = Console(stderr=True, highlight=False)

    tally = RunTally()
    from btuf_cli.running.tracefile import TraceFile

    traces = TraceFile(trace, keep=btlog is not None)
    interrupted = False
    wall_start = time.perf_counter()
    try:
        try:
            with simulator_output_to_stderr():
                interrupted = _simulate(spec, planned, jobs, count, registry, simulator, gui, plan, console,
                                        document.name, tally, traces)
        except KeyboardInterrupt:
            interrupted = True
        except SimulatorError as exc:
            if state["debug"] and not exc.details:  # details: printed with the error line
                import traceback

                traceback.print_exc()
            _write_trace(traces, btlog, document, registry)
            raise
        wall = time.perf_counter() - wall_start
        first = tally.kept.get(0)
        summary = None
        if tally.episodes:
            summary = _summary(tally, count, repeat, wall, goals.has_goal(document))
            summary.update({"tree": str(tree), "simulator": simulator, "scene": scene_name, "seed": seed})
            if required:
                summary["goal_required"] = True
            demonstrate = _demonstrate(summary, tree, world, count * repeat, required)
            if demonstrate:
                summary["demonstrate"] = demonstrate
            if interrupted:
                summary["interrupted"] = True
            if world is not None and first is not None and "world_file" in first:
                # the first episode's world: also after a failure, a limit or Ctrl-C
                _record(tree, summary, count, repeat, (world, first["world_file"]))
        _write_trace(traces, btlog, document, registry)
    finally:
        traces.discard()  # unless written: a run refused halfway leaves FILE as it was
    if not tally.episodes:
        say("btuf: interrupted")
        raise typer.Exit(130)
    if demo_node is not None:
        _write_demo(demo_path, first, document.nodes[demo_node], str(tree), simulator, scene_name, seed)
    if world is None:
        _record(tree, summary, count, repeat)
    if as_json:
        print_json(summary, ensure_ascii=False)
    required_by = "--require-goal" if require_goal else "the tree's require-goal setting"
    _print_summary(summary, tally.listed_episodes(), count, repeat, console, document, required_by)
    if interrupted:
        raise typer.Exit(130)
    done = summary["result"] == "SUCCESS" and (not required or summary["goal_met"] is True)
    raise typer.Exit(0 if done else 1)


# --- helpers ----------------------------------------------------------------------


def _refuse_outputs(tree, scene, world, trace, snapshot, btlog, record_demo, video) -> None:
    """No output of the run may replace the tree, the scene file, another output, or a file
    of btuf's other than its own kind: before the world's lock or anything else is made."""
    from btuf_cli.document import outputs

    demo_path = None
    if record_demo is not None:
        from btuf_cli.learning.record import parse_option

        demo_path = parse_option(record_demo)[1]
    inputs = [(tree, "the tree"), *outputs.scene_file(scene)]
    outputs.refuse_all([(world, "the world file", outputs.WORLD), (trace, "the trace", outputs.TRACE),
                        (btlog, "the Groot2 log", outputs.BTLOG), (demo_path, "the demonstration", outputs.DEMO),
                        (snapshot, "the snapshots", None), (video, "the video", None)], inputs)


def _demonstrate(summary: dict, tree: Path, world, runs: int, required: bool) -> str | None:
    """For one failed run: the commands that record a demonstration where it failed and add
    what it shows to the tree (`btuf learn --adapt`)."""
    import shlex

    failed = summary["result"] != "SUCCESS" or (required and summary.get("goal_met") is not True)
    if runs != 1 or not failed or summary.get("interrupted"):
        return None
    demo = shlex.quote(f"{tree.stem}_fix.jsonl")
    where = (f"--world {shlex.quote(str(world))}" if world is not None else
             " ".join(shlex.quote(w) for w in ("--simulator", summary["simulator"], *(
                 ("--scene", summary["scene"]) if summary.get("scene") else ()), "--seed", str(summary["seed"]))))
    return f"btuf demo record {demo} {where} && btuf learn {shlex.quote(str(tree))} {demo} --adapt"


def _run_options(simulator: str, scene: str | None, repeat: int, max_ticks: int | None, timeout: float) -> tuple:
    """The options that make a run what it was (its seed is each episode's own), for the
    `btuf run` commands its suggestions print: they must run the same world."""
    words = ["--simulator", simulator]
    if scene is not None:
        words += ["--scene", scene]
    if repeat > 1:
        words += ["--repeat", str(repeat)]
    if max_ticks is not None:
        words += ["--max-ticks", str(max_ticks)]
    if timeout != DEFAULT_TIMEOUT:
        words += ["--timeout", str(timeout)]
    return tuple(words)


def _warn_check(document, registry, simulator: str, scene: str | None, target: str) -> None:
    """`btuf check`'s errors as warnings before the run; the run goes ahead whatever they say."""
    from btuf_cli.analysis import check

    try:
        report = check.check(document, registry, simulator, scene, target=target)
    except Exception as exc:  # noqa: BLE001 - a check must never stop a run
        say(f"btuf: warning: the check before the run failed: {type(exc).__name__}: {exc}")
        return
    for finding in report.findings:
        if finding.severity == "error":
            say(f"btuf: warning: check: {finding.line()[len('error '):]}")


def _planned(seed: int, episodes: int, cells: list[dict], variation):
    """The run's episodes as (seed, scene overrides), made one by one as they are run:
    every seed SEED…SEED+N-1 in each grid cell."""
    for cell in cells:
        for number in range(episodes):
            yield seed + number, variation.overrides(seed + number, cell)


def _simulate(spec, planned, jobs, count, registry, simulator, gui, plan, console, title, tally, traces) -> bool:
    """Run every episode (in worker processes with --jobs), adding each to ``tally`` and
    its trace to ``traces`` as it ends (so the trace of finished episodes survives an
    error); returns whether it was interrupted."""
    from btuf_cli.running.episodes import draws, episode, make_world, release, run_tasks

    def finished(index: int, data: dict) -> None:
        traces.add(index, data.get("trace", ()))
        tally.add(index, data)

    if count > 1 and jobs > 1:
        progress = _progress(console, count)

        def on_done(data: dict, index: int) -> None:
            finished(index, data)
            progress.done_one(data)

        tasks = ((0, episode_seed, index, overrides) for index, (episode_seed, overrides) in enumerate(planned))
        with progress:
            return run_tasks([spec], tasks, min(jobs, count), on_done, count)
    sim = make_world(registry, simulator, gui, spec.sim_options, pictures=draws(spec))
    try:
        if spec.world is not None:
            from btuf_cli.running.world import require

            require(sim, simulator)
        if spec.video is not None:
            from btuf_cli.running.video import check_simulator

            check_simulator(sim, simulator, spec.video_camera)
        view = _view(console, count, title)
        with view:
            for index, (episode_seed, overrides) in enumerate(planned):
                data = episode(spec, episode_seed, registry, sim, plan, view, index if count > 1 else None,
                               overrides=overrides)
                finished(index, data)
                if count > 1:
                    view.done_one(data)
                if data.get("stopped") == "interrupted":
                    return True
    finally:
        release(sim)  # unless a session keeps it (and its window) for the next run
    return False


class _Quiet:
    """The view when nobody is looking: does nothing, costs nothing."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def attach(self, compiled, tracker=None):
        pass

    tick = None

    def done_one(self, data):
        pass


def _view(console, count: int, title: str):
    if console is None:
        return _Quiet()
    from btuf_cli.commands.live import EpisodeProgress, LiveView

    if count > 1:
        return EpisodeProgress(console, count)
    return LiveView(console, title=title)


def _progress(console, count: int):
    if console is None:
        return _Quiet()
    from btuf_cli.commands.live import EpisodeProgress

    return EpisodeProgress(console, count)


_PRIVATE = ("trace", "tracebacks", "world_file", "demo")


def _write_demo(path: str, data: dict, node, tree: str, simulator: str, scene: str | None, seed: int) -> None:
    """The demonstration --record-demo recorded, written atomically; none for an action
    that did not run to success (a teacher's failure teaches nothing)."""
    from btuf_cli.document import store
    from btuf_cli.learning import demo

    report = data["demo"]
    if report["result"] != "SUCCESS":
        what = "never ran" if report["result"] is None else f"ended with {report['result']}"
        raise BtufError(f"--record-demo {node.id}: {node.name} {what}; no demonstration written to {path}")
    if len(report["samples"]) < demo.MIN_SAMPLES:
        raise BtufError(f"--record-demo {node.id}: {node.name} ran only {len(report['samples'])} ticks "
                        f"(a demonstration needs {demo.MIN_SAMPLES}); no demonstration written to {path}")
    header = {"simulator": simulator, "scene": scene, "seed": seed, "bodies": report["bodies"],
              "conditions": report.get("conditions"), "world_facts": report.get("world_facts"),
              "source": f"btuf run {tree} --seed {seed}: {node.id} {node.name}"}
    store.write_atomic(Path(path), demo.dumps({k: v for k, v in header.items() if v is not None}, report["samples"]))
    say(f"btuf: recorded {len(report['samples'])} samples of {node.id} {node.name} in {path}")


def _clean(data: dict) -> dict:
    out = {k: v for k, v in data.items() if k not in _PRIVATE}
    if "runs" in out:
        out["runs"] = [_clean(r) for r in out["runs"]]
    return out


def _summary(tally, count: int, repeat: int, wall: float, has_goal: bool) -> dict:
    """The run's report from its running totals; several episodes list at most the first
    ``tally.listed`` one by one (``runs_omitted`` says how many more there were)."""
    listed = tally.listed_episodes()
    if count == 1:
        summary = _clean(listed[0])
        summary["wall_time"] = round(summary["wall_time"], 6)
        if repeat > 1:
            summary["repeat"] = repeat
            summary["successes"] = sum(r["result"] == "SUCCESS" for r in summary["runs"])
            summary["goals"] = sum(r["goal_met"] is True for r in summary["runs"])
        return summary
    runs = [_clean(r) for r in listed]
    first = tally.blamed()
    n = tally.episodes
    summary = {
        "result": "FAILURE" if tally.failed or n < count else "SUCCESS",
        "ticks": tally.ticks,
        "sim_time": round(float(tally.sim_time), 6),
        "wall_time": round(wall, 6),
        "failed_node": first["failed_node"] if first else None,
        "reason": (f"seed {first['seed']}: {first['reason']}" if first else None),
        "suggestions": first["suggestions"] if first else [],
        "hints": first["hints"] if first else [],
        "episodes": n,
        "successes": tally.successes,
        "success_rate": round(tally.successes / n, 6),
        "goal_met": tally.goal_met(),
        "goals": tally.goals,
        "goal_rate": round(tally.goals / n, 6) if has_goal else None,
        "broken_promises": [{"seed": r["seed"], **p} for r in runs for p in r.get("broken_promises", [])],
        "runs": runs,
    }
    if n > len(runs):
        summary["runs_omitted"] = n - len(runs)
    return summary


def _capped_jobs(jobs: int, count: int) -> int:
    """No more workers than episodes or cores: each worker is a whole simulator, and more
    of them than cores only adds start-up time and memory."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    capped = max(1, min(jobs, count, cores))
    if capped < jobs and count > 1:
        say(f"btuf: note: --jobs {jobs} runs {capped} workers ({cores} cores, {count} episodes)")
    return capped


def _write_trace(traces, btlog=None, document=None, registry=None) -> None:
    """Put the trace in place (a reader never sees half of it), and write the Groot2 log."""
    if btlog is not None:
        from btuf_cli.interchange.btlog import write_run

        unknown = write_run(btlog, document, registry, [{"trace": traces.lines}])
        if unknown:  # cannot happen for a trace of this very tree; said rather than hidden
            say(f"btuf: warning: {len(unknown)} node(s) of the trace are not in the log")
    traces.finish()


def _record(tree: Path, summary: dict, count: int, repeat: int, world: tuple | None = None) -> None:
    """Record the run in the tree's history; with ``world`` (its file, the world the run left),
    save the world file with it, so that both count the run or neither does (also after a
    failure, a limit or Ctrl-C)."""
    from btuf_cli.document import history

    entry = {k: summary.get(k) for k in ("result", "ticks", "sim_time", "wall_time", "failed_node", "reason",
                                         "simulator", "scene", "seed")}
    entry["goal_met"] = summary.get("goal_met")
    if count > 1:
        entry.update(episodes=summary["episodes"], successes=summary["successes"], goals=summary["goals"])
    if repeat > 1:
        entry.update(repeat=repeat, successes=summary.get("successes"), goals=summary.get("goals"))
    if summary.get("interrupted"):
        entry["interrupted"] = True
    from btuf_cli.document.transaction import append_locked, record_run

    if world is not None:
        from btuf_cli.document import store
        from btuf_cli.running import world as worlds

        path, doc = world
        try:
            record_run(tree, history.run_entry(entry), store.target(path), worlds.encode(doc))
        except BtufError as exc:
            raise BtufError(f"the run was not saved (neither {path} nor the tree's history changed): {exc}") from None
        return
    try:
        append_locked(tree, history.run_entry(entry))
    except (OSError, BtufError) as exc:
        say(f"btuf: warning: the run was not recorded in the tree's history: {exc}")


def _headline(summary: dict, document) -> tuple[str, str]:
    """The result as people read it: SUCCESS says whether the goal holds. (text, colour)"""
    ok = summary["result"] == "SUCCESS"
    doubt = "red" if summary.get("goal_required") else "yellow"  # a success that may not have done the job
    if ok and summary.get("goal_met") is False:
        node = document.nodes.get(summary.get("failed_node") or "")
        goal = f"the goal {node.display_name}" if node is not None else "the goal"
        return f"SUCCESS, but {goal} does not hold", doubt
    if ok and summary.get("goal_met") is None and summary.get("goal"):
        return "SUCCESS, but whether the goal holds is unknown", doubt
    return summary["result"], "green" if ok else "red"


def _print_summary(summary: dict, results: list[dict], count: int, repeat: int, console, document,
                   required_by: str = "--require-goal") -> None:
    ok = summary["result"] == "SUCCESS"
    lines = []
    if count > 1:
        colour = "green" if ok else "red"
        goal = goal_rate = ""
        if summary.get("goal_rate") is not None:
            held = "green" if summary["goals"] == summary["episodes"] else "red" if summary.get("goal_required") else "yellow"
            goal = f", [{held}]the goal held in {summary['goals']}[/]"
            goal_rate = f", goal rate {summary['goal_rate']:.0%}"
        lines.append(
            f"[{colour}]{summary['successes']} of {summary['episodes']} episodes succeeded[/]{goal} "
            f"(success rate {summary['success_rate']:.0%}{goal_rate}; {summary['ticks']} ticks, "
            f"{summary['sim_time']:.2f} s simulated, {summary['wall_time']:.2f} s wall)"
        )
    else:
        text, colour = _headline(summary, document)
        runs = f"{summary['successes']} of {repeat} runs succeeded; " if repeat > 1 else ""
        lines.append(
            f"[{colour}]{markup(text)}[/] ({runs}{summary['ticks']} ticks, "
            f"{summary['sim_time']:.2f} s simulated, {summary['wall_time']:.2f} s wall)"
        )
    if summary.get("interrupted"):
        lines.insert(0, "[yellow]interrupted (Ctrl-C)[/]: the tree was stopped and the simulator closed")
    if summary.get("reason"):
        node = summary.get("failed_node")
        what = "failed" if not ok else "goal"
        lines.append(f"  {what}: {markup(node + ': ') if node else ''}{markup(summary['reason'])}")
    if ok and summary.get("goal") == {}:
        from btuf_cli.running.goals import has_goal

        why = "no goal of the tree took part in the success" if has_goal(document) else "the tree has no goal condition"
        lines.append(f"  [dim]{why}, so whether the job was done is not checked[/]")
    for data in results:
        where = f"seed {data['seed']}: " if count > 1 else ""
        for run in data.get("runs", [data]):
            for error in run.get("errors", []):
                lines.append(f"  [red]error[/] in {markup(str(error['node']))}: {markup(where + error['message'])}")
            for broken in run.get("broken_promises", []):
                lines.append(f"  [yellow]broken promise[/] in {markup(broken['node'])} at tick {broken['tick']}: "
                             f"{markup(where + broken['message'])}")
    if summary.get("runs_omitted"):
        lines.append(f"  [dim]the report lists the first {len(summary['runs'])} episodes one by one (their errors and "
                     f"broken promises too); the totals count all {summary['episodes']}[/]")
    if summary.get("goal_required") and ok and summary.get("goal_met") is not True:
        lines.append(f"  the goal is required ({required_by}): exit 1")
    if summary.get("suggestions"):
        lines.append("  to adapt the tree, try:")
        for suggested, why in zip(summary["suggestions"], summary.get("hints", [])):
            lines.append(f"    [bold]{markup(suggested)}[/]")
            lines.append(f"      [dim]{markup(why)}[/]")
    if summary.get("demonstrate"):
        lines.append(f"  {'or ' if summary.get('suggestions') else ''}show btuf what to do, and learn it into the tree:")
        lines.append(f"    [bold]{markup(summary['demonstrate'])}[/]")
    if console is None:
        from rich.console import Console

        console = Console(stderr=True, highlight=False, soft_wrap=True, no_color=True)
    for line in lines:
        console.print(line, soft_wrap=True)
    if state["debug"]:
        for data in results:
            for run in data.get("runs", [data]):
                for tb in run.get("tracebacks", []):
                    print(tb, file=sys.stderr, end="")
