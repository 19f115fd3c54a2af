"""The `run` command (registered on btuf's app): compile the tree, tick it in a simulator, report.

Only cheap modules are imported at module level; py_trees, the simulator and rich
are imported inside the command, so editing commands never pay for them.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Optional

import typer

from .cli import _state, app, command  # noqa: F401  (app: the command registers on it)
from .errors import BAD_INPUT, BtufError, SimulatorError

DEFAULT_TIMEOUT = 600.0


@command("run")
def run_cmd(
    tree: Path = typer.Argument(..., help="The tree file (TOML); it is never changed.", metavar="TREE"),
    scene: Optional[str] = typer.Option(
        None, "--scene", help="A scene registered by a plugin, or a scene file (default: the simulator's first scene)."
    ),
    simulator: str = typer.Option("pybullet", "--simulator", help="The simulator (`null` dry-runs the tree's logic)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the world's randomization."),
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
):
    """Run the tree in a simulator until its root succeeds or fails; exit 0 on success, 1 on failure."""
    import gc

    gc.enable()  # off for one-shot commands (__main__.py); physics runs are long and make cycles
    from . import store
    from .episodes import Spec, episode, make_world, resolve_scene, run_parallel
    from .plugins import load_registry, warn_broken

    if repeat < 1:
        raise BtufError("--repeat must be at least 1")
    if episodes is not None and episodes < 1:
        raise BtufError("--episodes must be at least 1")
    if jobs < 1:
        raise BtufError("--jobs must be at least 1")
    if max_ticks is not None and max_ticks < 1:
        raise BtufError("--max-ticks must be at least 1")
    if not 0 < timeout < float("inf"):  # also refuses nan, which compares false with everything
        raise BtufError("--timeout must be a positive, finite number of simulated seconds")
    if episodes is not None and repeat > 1:
        raise BtufError("--repeat and --episodes cannot be combined (an episode is one fresh world)")

    if btlog is not None:
        from .interchange.btlog import checked_path

        checked_path(btlog)
    if gui and jobs > 1 and (episodes or 1) > 1:
        raise BtufError("--gui cannot be combined with --jobs (one window per process)")
    if gui and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise BtufError("--gui needs a display, and DISPLAY is not set (run without --gui, or use --snapshot DIR)")

    for output, what in ((trace, "the trace"), (snapshot, "the snapshots"), (btlog, "the Groot2 log")):
        if output is not None:
            store.refuse_overwrite(output, tree, what)
    if snapshot is not None and snapshot.exists() and not snapshot.is_dir():
        raise BtufError(f"--snapshot {snapshot}: is a file; give a folder for the pictures")
    jobs = _capped_jobs(jobs, episodes or 1)
    text = store.read_text(tree)
    document = store.loads(text, str(tree))
    registry = load_registry(_state["no_plugins"])
    warn_broken(registry)
    if simulator not in registry.entries["simulators"]:
        make_world(registry, simulator, gui)  # raises the explained error
    scene_name, scene_path = resolve_scene(registry, simulator, scene)

    from . import compile as compiler

    plan = compiler.plan(document, registry, simulator)
    _warn_check(document, registry, simulator, scene_name, str(tree))
    count = episodes or 1
    seeds = [seed + i for i in range(count)]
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
        no_plugins=_state["no_plugins"],
        pace=gui,
        run_options=_run_options(simulator, scene, repeat, max_ticks, timeout),
    )
    console = None
    if sys.stderr.isatty():
        from rich.console import Console

        console = Console(stderr=True, highlight=False)

    results: list[dict] = []
    interrupted = False
    wall_start = time.perf_counter()
    try:
        with _simulator_output_to_stderr():
            results, interrupted = _simulate(spec, seeds, jobs, count, registry, simulator, gui, plan, console,
                                             document.name, results)
    except KeyboardInterrupt:
        interrupted = True
    except SimulatorError as exc:
        results = getattr(exc, "results", None) or results
        if _state["debug"]:
            import traceback

            traceback.print_exc()
        _write_trace(trace, results, btlog, document, registry)
        raise
    wall = time.perf_counter() - wall_start
    _write_trace(trace, results, btlog, document, registry)
    if not results:
        print("btuf: interrupted", file=sys.stderr)
        raise typer.Exit(130)

    summary = _summary(results, count, repeat, wall)
    summary.update({"tree": str(tree), "simulator": simulator, "scene": scene_name, "seed": seed})
    if interrupted:
        summary["interrupted"] = True
    _record(tree, summary, count, repeat)
    if as_json:
        print(json.dumps(summary, ensure_ascii=False))
    _print_summary(summary, results, count, repeat, console)
    if interrupted:
        raise typer.Exit(130)
    raise typer.Exit(0 if summary["result"] == "SUCCESS" else 1)


# --- helpers ----------------------------------------------------------------------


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
    from . import check

    try:
        report = check.check(document, registry, simulator, scene, target=target)
    except Exception as exc:  # noqa: BLE001 - a check must never stop a run
        print(f"btuf: warning: the check before the run failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return
    for finding in report.findings:
        if finding.severity == "error":
            print(f"btuf: warning: check: {finding.line()[len('error '):]}", file=sys.stderr)


def _simulate(spec, seeds, jobs, count, registry, simulator, gui, plan, console, title, results):
    """Run every episode (in worker processes with --jobs), appending to ``results``
    (so a trace of finished episodes survives an error); returns (results, interrupted)."""
    from .episodes import episode, make_world, run_parallel

    interrupted = False
    if count > 1 and jobs > 1:
        progress = _progress(console, count)
        with progress:
            results, interrupted = run_parallel(spec, seeds, min(jobs, count), on_done=progress.done_one)
    else:
        sim = make_world(registry, simulator, gui)
        try:
            view = _view(console, count, title)
            with view:
                for index, episode_seed in enumerate(seeds):
                    data = episode(spec, episode_seed, registry, sim, plan, view, index if count > 1 else None)
                    results.append(data)
                    if count > 1:
                        view.done_one(data)
                    if data.get("stopped") == "interrupted":
                        interrupted = True
                        break
        finally:
            try:
                sim.close()
            except Exception as exc:  # noqa: BLE001
                print(f"btuf: warning: the simulator failed to close: {type(exc).__name__}: {exc}", file=sys.stderr)
    return results, interrupted


@contextlib.contextmanager
def _simulator_output_to_stderr():
    """Simulators written in C print on file descriptor 1 (PyBullet's window talks a lot);
    stdout belongs to btuf's own output (--json), so point fd 1 at stderr meanwhile.
    Worker processes started inside inherit it."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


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
    from .live import EpisodeProgress, LiveView

    if count > 1:
        return EpisodeProgress(console, count)
    return LiveView(console, title=title)


def _progress(console, count: int):
    if console is None:
        return _Quiet()
    from .live import EpisodeProgress

    return EpisodeProgress(console, count)


_PRIVATE = ("trace", "tracebacks")


def _clean(data: dict) -> dict:
    out = {k: v for k, v in data.items() if k not in _PRIVATE}
    if "runs" in out:
        out["runs"] = [_clean(r) for r in out["runs"]]
    return out


def _summary(results: list[dict], count: int, repeat: int, wall: float) -> dict:
    if count == 1:
        summary = _clean(results[0])
        summary["wall_time"] = round(summary["wall_time"], 6)
        if repeat > 1:
            summary["repeat"] = repeat
            summary["successes"] = sum(r["result"] == "SUCCESS" for r in summary["runs"])
        return summary
    runs = [_clean(r) for r in results]
    failed = next((r for r in runs if r["result"] != "SUCCESS"), None)
    successes = sum(r["result"] == "SUCCESS" for r in runs)
    return {
        "result": "FAILURE" if failed or len(runs) < count else "SUCCESS",
        "ticks": sum(r["ticks"] for r in runs),
        "sim_time": round(sum(r["sim_time"] for r in runs), 6),
        "wall_time": round(wall, 6),
        "failed_node": failed["failed_node"] if failed else None,
        "reason": (f"seed {failed['seed']}: {failed['reason']}" if failed else None),
        "suggestions": failed["suggestions"] if failed else [],
        "hints": failed["hints"] if failed else [],
        "episodes": len(runs),
        "successes": successes,
        "success_rate": round(successes / len(runs), 6),
        "runs": runs,
    }


def _capped_jobs(jobs: int, count: int) -> int:
    """No more workers than episodes or cores: each worker is a whole simulator, and more
    of them than cores only adds start-up time and memory."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    capped = max(1, min(jobs, count, cores))
    if capped < jobs and count > 1:
        print(f"btuf: note: --jobs {jobs} runs {capped} workers ({cores} cores, {count} episodes)", file=sys.stderr)
    return capped


def _write_trace(path: Optional[Path], results: list[dict], btlog=None, document=None, registry=None) -> None:
    """Write the trace atomically (a reader never sees half of it), and the Groot2 log."""
    if btlog is not None:
        from .cli_interchange import write_run_log

        write_run_log(btlog, document, registry, results)
    if path is None:
        return
    from . import store

    lines = [json.dumps(line, ensure_ascii=False, separators=(",", ":")) + "\n"
             for data in results for line in data.get("trace", ())]
    try:
        store.write_atomic(path, "".join(lines))
    except BtufError as exc:
        raise BtufError(f"cannot write the trace: {exc}", BAD_INPUT) from None


def _record(tree: Path, summary: dict, count: int, repeat: int) -> None:
    from . import history

    entry = {k: summary.get(k) for k in ("result", "ticks", "sim_time", "wall_time", "failed_node", "reason",
                                         "simulator", "scene", "seed")}
    if count > 1:
        entry.update(episodes=summary["episodes"], successes=summary["successes"])
    if repeat > 1:
        entry.update(repeat=repeat, successes=summary.get("successes"))
    if summary.get("interrupted"):
        entry["interrupted"] = True
    from .transaction import append_locked

    try:
        append_locked(tree, history.run_entry(entry))
    except (OSError, BtufError) as exc:
        print(f"btuf: warning: the run was not recorded in the tree's history: {exc}", file=sys.stderr)


def _print_summary(summary: dict, results: list[dict], count: int, repeat: int, console) -> None:
    from rich.markup import escape

    ok = summary["result"] == "SUCCESS"
    colour = "green" if ok else "red"
    lines = []
    if count > 1:
        lines.append(
            f"[{colour}]{summary['successes']} of {summary['episodes']} episodes succeeded[/] "
            f"(success rate {summary['success_rate']:.0%}; {summary['ticks']} ticks, "
            f"{summary['sim_time']:.2f} s simulated, {summary['wall_time']:.2f} s wall)"
        )
    else:
        runs = f"{summary['successes']} of {repeat} runs succeeded; " if repeat > 1 else ""
        lines.append(
            f"[{colour}]{summary['result']}[/] ({runs}{summary['ticks']} ticks, "
            f"{summary['sim_time']:.2f} s simulated, {summary['wall_time']:.2f} s wall)"
        )
    if summary.get("interrupted"):
        lines.insert(0, "[yellow]interrupted (Ctrl-C)[/]: the tree was stopped and the simulator closed")
    if not ok and summary.get("reason"):
        node = summary.get("failed_node")
        lines.append(f"  failed: {escape(node + ': ') if node else ''}{escape(summary['reason'])}")
    for data in results:
        for run in data.get("runs", [data]):
            for error in run.get("errors", []):
                lines.append(f"  [red]error[/] in {escape(str(error['node']))}: {escape(error['message'])}")
    if summary.get("suggestions"):
        lines.append("  to adapt the tree, try:")
        for command, why in zip(summary["suggestions"], summary.get("hints", [])):
            lines.append(f"    [bold]{escape(command)}[/]")
            lines.append(f"      [dim]{escape(why)}[/]")
    if console is None:
        from rich.console import Console

        console = Console(stderr=True, highlight=False, soft_wrap=True, no_color=True)
    for line in lines:
        console.print(line, soft_wrap=True)
    if _state["debug"]:
        for data in results:
            for run in data.get("runs", [data]):
                for tb in run.get("tracebacks", []):
                    print(tb, file=sys.stderr, end="")
