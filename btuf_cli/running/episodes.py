"""Runs of a tree in a world: one episode (reset the world, build the tree, tick it
``repeat`` times), and many episodes in this process or in worker processes.

An episode depends only on the tree, the simulator, the scene and its seed, so
``--jobs 2`` gives the same results as ``--jobs 1`` (wall times aside). The py_trees
blackboard is process-global: it is cleared at the start of every episode.
"""

from __future__ import annotations

import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterable

from btuf_cli.errors import INTERNAL, BtufError, SimulatorError
from btuf_cli.text import say


@dataclass(frozen=True)
class Spec:
    """Everything an episode needs, picklable for worker processes."""

    tree_text: str
    tree_where: str  # the path as the user gave it (for messages and suggestions)
    simulator: str
    scene: str | None
    gui: bool = False
    repeat: int = 1
    max_ticks: int | None = None
    timeout: float | None = None
    trace: bool = False
    snapshot: str | None = None  # a folder
    snapshot_per_episode: bool = False
    no_plugins: bool | None = None
    pace: bool = False
    check_goal: bool = True  # the final goal check after a run that succeeded (goals.py)
    check_promises: bool = True  # what each succeeding skill declares it achieves (promises.py)
    sim_options: dict | None = None  # --sim-option: keyword arguments of the simulator's factory
    # --world: {"where": the file as given, "scene": the scene's name, "doc": the saved world or None}
    world: dict | None = None
    record_demo: str | None = None  # --record-demo: the leaf whose first run is recorded (learning/record.py)
    video: str | None = None  # --video: a .mp4/.gif file, or with several episodes a folder (video.py)
    video_fps: float = 10.0
    video_camera: str = "wide"
    run_options: tuple = ()  # the run's options as words, kept in the `btuf run` commands it suggests
    debug: bool = False  # --debug is on: tracebacks are printed, so it is not suggested
    # The learned-skill folders of the command (skills/ beside its tree too), for its workers.
    skill_folders: tuple = field(default_factory=lambda: _skill_folders())


def _skill_folders() -> tuple:
    from btuf_cli.learning import skillfile

    return tuple(str(f) for f in skillfile.folders())


#: Simulators kept alive between runs (``btuf session``: one world and its window), by
#: (simulator, gui); None in one-shot commands, where every run starts its own.
kept_worlds: dict | None = None


def kept(sim) -> bool:
    return kept_worlds is not None and any(s is sim for s in kept_worlds.values())


def release(sim) -> None:
    """Close a simulator unless a session keeps it."""
    if not kept(sim):
        close_world(sim)


def draws(spec: Spec) -> bool:
    """Whether a run of ``spec`` takes pictures of its world (a window, snapshots, a video)."""
    return bool(spec.gui or spec.snapshot or spec.video)


def make_world(registry, simulator: str, gui: bool, options: dict | None = None, pictures: bool = True):
    """Start the simulator as ``factory(gui=gui, **options)`` (or hand out the one a session
    keeps): BtufError (exit 2) when it is not installed or refuses an option,
    SimulatorError (exit 3) when it fails. ``pictures=False`` tells a simulator that offers
    the ``pictures`` attribute that nothing will be drawn, so it may load less; a session's
    world is always drawable, as a later command may draw it."""
    if kept_worlds is not None and (simulator, gui) in kept_worlds:
        return kept_worlds[simulator, gui]
    sim = _start_world(registry, simulator, gui, options)
    if kept_worlds is not None:
        kept_worlds[simulator, gui] = sim
    elif not pictures and hasattr(sim, "pictures"):
        sim.pictures = False
    return sim


def _start_world(registry, simulator: str, gui: bool, options: dict | None = None):
    from btuf_cli.running.compile import resolve_factory

    if simulator not in registry.entries["simulators"]:
        from btuf_cli.sharing.requirements import unknown_simulator

        raise BtufError(f"{unknown_simulator(simulator, registry)} (`--simulator null` dry-runs a tree's logic)")
    entry = registry.find("simulators", simulator)
    factory = resolve_factory(entry.record.factory if entry.record else entry.factory, f"simulator {simulator!r}")
    try:
        return factory(gui=gui, **(options or {}))
    except BtufError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise SimulatorError(f"simulator {simulator!r} failed to start: {type(exc).__name__}: {exc}",
                             traceback.format_exc()) from None


def close_world(sim) -> None:
    """Close the simulator; one that fails to close costs a warning, never the results."""
    try:
        sim.close()
    except Exception as exc:  # noqa: BLE001
        say(f"btuf: warning: the simulator failed to close: {type(exc).__name__}: {exc}")


def resolve_scene(registry, simulator: str, scene: str | None) -> tuple[str | None, str | None]:
    """(name, path) of a scene registered for ``simulator``, or of a scene file; default: its first scene."""
    scenes = [e for entries in registry.entries["scenes"].values() for e in entries if e.simulator == simulator]
    if scene is None:
        return (scenes[0].name, scenes[0].path) if scenes else (None, None)
    for entry in scenes:
        if entry.name == scene:
            return entry.name, entry.path
    path = Path(scene)
    if path.is_file():
        return scene, str(path.resolve())
    others = registry.entries["scenes"].get(scene, [])
    if others:
        sims = ", ".join(sorted({e.simulator for e in others}))
        raise BtufError(f"scene {scene!r} is for simulator {sims}, not {simulator!r}")
    names = ", ".join(e.name for e in scenes) or "none registered"
    raise BtufError(f"unknown scene {scene!r}: not a scene of {simulator!r} ({names}) and no such file")


def _snapshot(sim, folder: Path | None, name: str, warned: list) -> None:
    if folder is None:
        return
    take = getattr(sim, "snapshot", None)
    if take is None:
        if not warned:
            warned.append(True)
            say("btuf: warning: this simulator cannot take snapshots; --snapshot ignored")
        return
    from btuf_cli.document import store

    folder.mkdir(parents=True, exist_ok=True)
    try:
        fresh = store.fresh_beside(folder / name)  # a link planted at NAME is replaced, not written through
        try:
            take(str(fresh))
            store.install(str(fresh), folder / name)
        finally:
            store.drop_fresh(fresh)
    except Exception as exc:  # noqa: BLE001 - a picture is never worth a failed run
        if not warned:
            warned.append(True)
            say(f"btuf: warning: snapshot {name} failed: {type(exc).__name__}: {exc}")


def episode(spec: Spec, seed: int, registry, sim, plan, live=None, index: int | None = None,
            should_stop=None, overrides: dict | None = None) -> dict:
    """Reset the world with ``seed`` (and the scene ``overrides`` of --vary/--disturb),
    build the tree and run it ``spec.repeat`` times."""
    import py_trees

    from btuf_cli.running import compile as compiler
    from btuf_cli.running import engine, goals, promises, suggest
    from btuf_cli.document import store

    tree = store.loads(spec.tree_text, spec.tree_where)
    folder = None
    if spec.snapshot:
        folder = Path(spec.snapshot) / (f"seed-{seed}" if spec.snapshot_per_episode else "")
    warned: list = []
    from btuf_cli.running import world as worlds

    saved = spec.world["doc"] if spec.world else None
    worlds.begin(sim, saved, spec.scene, seed, spec.world and spec.world["where"], spec.no_plugins, overrides)
    compiled = compiler.build(plan, sim)
    _snapshot(sim, folder, "start.png", warned)
    took_failure = []

    def failure_picture(*_):
        if not took_failure:
            took_failure.append(True)
            _snapshot(sim, folder, "failure.png", warned)

    def on_failure(failure, _behaviour):
        suggest.evaluate_facts(compiled, registry, spec.simulator, sim, failure)
        failure_picture()

    on_tick = getattr(live, "tick", None)
    recorder = None
    if spec.record_demo is not None:
        from btuf_cli.learning.record import Recorder

        recorder = Recorder(compiled, spec.record_demo, sim)
        on_tick = recorder if on_tick is None else _both(on_tick, recorder)
    runs = []
    trace: list = []
    video = _video(spec, sim, seed, index)
    if video is not None:
        on_tick = video if on_tick is None else _both(on_tick, video)
    try:
        for number in range(spec.repeat):
            if number:
                compiler.reset(compiled)
            tracker = engine.Tracker()
            if live is not None:
                live.attach(compiled, tracker)
            promised = promises.Promises(compiled, registry, spec.simulator, sim) if spec.check_promises else None
            try:
                result = engine.run(
                    compiled,
                    sim,
                    max_ticks=spec.max_ticks,
                    timeout=spec.timeout,
                    tracker=tracker,
                    on_tick=on_tick,
                    on_failure=on_failure,
                    on_action_failure=failure_picture if folder is not None else None,
                    on_success=promised if promised is not None and promised.promised else None,
                    pace=spec.pace,
                    should_stop=should_stop,
                )
            except BaseException:
                try:
                    compiled.root.stop(py_trees.common.Status.INVALID)
                except Exception:  # noqa: BLE001
                    pass
                raise
            goal = goals.check(compiled, tracker, result.ticks) if spec.check_goal and result.ok else None
            if spec.trace:
                extra = {}
                if index is not None:
                    extra["episode"] = index
                if spec.repeat > 1:
                    extra["run"] = number
                trace.extend(tracker.lines(compiled, extra or None))
                if goal is not None:
                    trace.extend(goals.trace_lines(goal, compiled, result.ticks, sim.time, extra or None))
            data = result.as_dict()
            data.update(goal.as_dict() if goal is not None else {"goal": None, "goal_met": None, "goal_undone": None})
            failure = result.failure
            if goal is not None and goal.failure is not None:  # a success whose goal does not hold
                failure = goal.failure
                data["failed_node"], data["reason"] = failure.node, failure.reason
            data["broken_promises"] = promised.broken if promised is not None else []
            advice = suggest.suggest(tree, spec.tree_where, registry, spec.simulator, failure,
                                     (*spec.run_options, "--seed", str(seed)), debug=spec.debug)
            data["suggestions"] = [command for command, _ in advice]
            data["hints"] = [why for _, why in advice]
            data["facts"] = dict(result.failure.facts) if result.failure else {}
            data["tracebacks"] = [tb for _, _, tb in result.errors]
            if spec.repeat > 1:
                data = {"run": number, **data}
            runs.append(data)
            if result.stopped == "interrupted":
                break
    except BaseException:
        if video is not None:
            video.discard()
        raise
    if video is not None:
        video.close()
    _snapshot(sim, folder, "end.png", warned)
    summary = combine(runs) if spec.repeat > 1 else dict(runs[0])
    summary = {"seed": seed, **({"vary": overrides} if overrides else {}), **summary}
    if callable(getattr(sim, "state", None)):  # optional: the world as the run left it
        try:
            summary["world"] = sim.state()
        except Exception as exc:  # noqa: BLE001 - a report detail is never worth a failed run
            summary["world"] = {"error": f"{type(exc).__name__}: {exc}"}
    if spec.repeat > 1:
        summary["runs"] = runs
    if spec.world is not None:  # saved by the caller once the run is reported
        before = saved["runs"] if saved is not None else 0
        summary["world_file"] = worlds.capture(sim, spec.simulator, spec.world["scene"], spec.scene, seed,
                                               before + len(runs))
    summary["trace"] = trace
    if recorder is not None:
        summary["demo"] = recorder.report()
    return summary


def _video(spec: Spec, sim, seed: int, index: int | None):
    """The episode's video recorder, if ``--video`` asked for one."""
    if spec.video is None:
        return None
    from btuf_cli.running.video import Video

    path = Path(spec.video)
    if index is not None:  # several episodes: one video per seed in the folder
        path = path / f"seed-{seed}.mp4"
    return Video(sim, path, spec.video_fps, spec.video_camera)


def _both(first, second):
    def on_tick(tick, final=False):
        first(tick, final)
        second(tick, final)
    return on_tick


def goal_met(runs: list[dict]) -> bool | None:
    """Several runs' goal: False when one success left its goal unmet, True when every
    run's goal held, else None (a run failed, or a goal could not be checked)."""
    met = [r.get("goal_met") for r in runs]
    if any(m is False for m in met):
        return False
    return True if met and all(m is True for m in met) else None


def blamed(runs: list[dict]) -> dict | None:
    """The run a report of several blames: the first that failed, else the first
    success whose goal does not hold."""
    return (next((r for r in runs if r["result"] != "SUCCESS"), None)
            or next((r for r in runs if r.get("goal_met") is False), None))


def combine(runs: list[dict]) -> dict:
    """One result for several runs: SUCCESS when every run succeeded; the first failure's details."""
    failed = next((r for r in runs if r["result"] != "SUCCESS"), None)
    first = blamed(runs)
    last = runs[-1]
    return {
        "result": "FAILURE" if failed else "SUCCESS",
        "ticks": sum(r["ticks"] for r in runs),
        "sim_time": round(sum(r["sim_time"] for r in runs), 6),
        "wall_time": round(sum(r["wall_time"] for r in runs), 6),
        "failed_node": first["failed_node"] if first else None,
        "reason": first["reason"] if first else None,
        "stopped": next((r["stopped"] for r in runs if r.get("stopped")), None),
        "errors": [e for r in runs for e in r["errors"]],
        "broken_promises": [p for r in runs for p in r.get("broken_promises", [])],
        "goal": (first or last).get("goal"),
        "goal_met": goal_met(runs),
        "goal_undone": (first or last).get("goal_undone"),
        "suggestions": first["suggestions"] if first else [],
        "hints": first["hints"] if first else [],
        "facts": first.get("facts", {}) if failed else {},
        "tracebacks": [t for r in runs for t in r.get("tracebacks", [])],
    }


# --- worker processes -----------------------------------------------------------

_WORKER: dict = {}


def worker_init(specs: list[dict], stop) -> None:
    """Start a worker: it builds its registry and world once, at its first episode, and
    reuses them for every episode (of any of the trees ``specs`` describe)."""
    _WORKER.clear()
    _WORKER["specs"] = [Spec(**spec) for spec in specs]
    _WORKER["stop"] = stop


def worker_add(spec: dict) -> int:
    """The index of the tree ``spec`` among a worker's, added when it is new: a command
    that tries many trees one after another (btuf repair) keeps the same workers, and
    each worker its world, for all of them."""
    spec = Spec(**spec)
    specs = _WORKER["specs"]
    if spec not in specs:
        specs.append(spec)
    return specs.index(spec)


def worker_episode(task: tuple) -> dict:
    """One episode in a worker: ``task`` is (spec index, seed, episode index, scene overrides)."""
    from btuf_cli.running import compile as compiler
    from btuf_cli.document import store
    from btuf_cli.plugins.registry import load_registry

    which, seed, index, overrides = task
    spec: Spec = _WORKER["specs"][which]
    stop = _WORKER["stop"]
    if stop.is_set():
        return {"seed": seed, "skipped": True}
    try:
        if "registry" not in _WORKER:
            from btuf_cli.learning import skillfile

            skillfile.pin(spec.skill_folders)
            registry = load_registry(spec.no_plugins)
            _WORKER["registry"], _WORKER["plans"] = registry, {}
            _WORKER["sim"] = sim = make_world(registry, spec.simulator, False, spec.sim_options,
                                              pictures=any(draws(s) for s in _WORKER["specs"]))
            from multiprocessing.util import Finalize

            Finalize(None, close_world, (sim,), exitpriority=10)  # when the worker exits
        plans = _WORKER["plans"]
        if which not in plans:
            tree = store.loads(spec.tree_text, spec.tree_where)
            plans[which] = compiler.plan(tree, _WORKER["registry"], spec.simulator)
        return episode(spec, seed, _WORKER["registry"], _WORKER["sim"], plans[which], index=index,
                       should_stop=stop.is_set, overrides=overrides)
    except BtufError as exc:
        return {"seed": seed, "error": str(exc), "code": exc.code, "traceback": exc.details}
    except Exception as exc:  # noqa: BLE001
        return {"seed": seed, "error": f"internal error: {type(exc).__name__}: {exc}", "code": INTERNAL,
                "traceback": traceback.format_exc()}


def worker_close() -> None:
    """Close the world a worker started in this process (the in-process executor)."""
    sim = _WORKER.pop("sim", None)
    if sim is not None:
        close_world(sim)
    _WORKER.clear()


class WorkerDied(SimulatorError):
    """A worker process ended without a result (exit 3); the episodes that finished
    were handed on as they ended, so their trace is still written."""


#: Tasks handed to the pool per worker ahead of their turn: enough to keep every worker
#: busy, few enough that memory does not grow with the number of episodes.
AHEAD = 4


def run_tasks(specs: list[Spec], tasks: Iterable[tuple], jobs: int, on_done, count: int) -> bool:
    """``count`` episodes in ``jobs`` worker processes (spawned: no state is shared with
    this one); ``tasks`` as ``worker_episode`` takes them, read as the workers need them
    (a generator of 10⁹ is fine); ``on_done(result, task number)`` as each ends, in the
    order they end. Returns whether the run was interrupted (Ctrl-C): then pending
    episodes are cancelled, running ones are stopped (SIGINT) and what they report is
    handed on.

    The workers keep the current folder off their module path (``children``): a
    ``pickle.py`` lying there is not run as btuf's code.
    """
    from btuf_cli.children import safe_python_children

    with safe_python_children():
        return _run_pool(specs, iter(enumerate(tasks)), jobs, on_done, count)


def _run_pool(specs, numbered, jobs, on_done, count) -> bool:
    import multiprocessing
    import signal
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context("spawn")
    pending: dict = {}  # future: task number
    finished = 0
    interrupted = False

    def submit_more():
        while len(pending) < jobs * AHEAD:
            item = next(numbered, None)
            if item is None:
                return
            pending[pool.submit(worker_episode, item[1])] = item[0]

    def hand_on(data, n):
        nonlocal finished
        finished += 1
        on_done(data, n)

    # Workers start with Ctrl-C ignored (an ignored signal stays ignored in a spawned
    # process): a SIGINT to the whole process group then reaches only this process,
    # which stops the workers through ``stop``. A worker hit by SIGINT in the middle of
    # the pool's bookkeeping could otherwise hang the pool. The first tasks start every
    # worker; the pool starts no other.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        stop = context.Event()
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=worker_init,
                                   initargs=([asdict(spec) for spec in specs], stop))
        submit_more()
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in sorted(done, key=pending.get):
                n = pending.pop(future)
                data = future.result()
                if "error" in data:
                    raise BtufError(f"episode with seed {data['seed']}: {data['error']}", data.get("code", INTERNAL),
                                    data.get("traceback"))
                hand_on(data, n)
                if data.get("stopped") == "interrupted":
                    raise KeyboardInterrupt
            submit_more()
    except BrokenProcessPool:
        stop.set()
        raise WorkerDied(
            f"a worker process died (killed by the system? out of memory?) after {finished} of "
            f"{count} episodes; the finished ones are in the trace"
        ) from None
    except KeyboardInterrupt:
        interrupted = True
        stop.set()  # running episodes end as interrupted within 64 ticks (engine.run's should_stop)
        for future in pending:
            future.cancel()
        for future, n in sorted(pending.items(), key=lambda item: item[1]):
            if future.cancelled():
                continue
            try:
                data = future.result(timeout=30)
            except BaseException:  # noqa: BLE001 - a worker killed by the interrupt
                continue
            if "error" not in data and not data.get("skipped"):
                hand_on(data, n)
    except BaseException:
        stop.set()
        for future in pending:
            future.cancel()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return interrupted
