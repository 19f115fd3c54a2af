"""Runs of a tree in a world: one episode (reset the world, build the tree, tick it
``repeat`` times), and many episodes in this process or in worker processes.

An episode depends only on the tree, the simulator, the scene and its seed, so
``--jobs 2`` gives the same results as ``--jobs 1`` (wall times aside). The py_trees
blackboard is process-global: it is cleared at the start of every episode.
"""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from .errors import INTERNAL, BtufError, SimulatorError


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
    run_options: tuple = ()  # the run's options as words, kept in the `btuf run` commands it suggests


def make_world(registry, simulator: str, gui: bool):
    """Start the simulator: BtufError (exit 2) when it is not installed, SimulatorError (exit 3) when it fails."""
    from .compile import resolve_factory

    if simulator not in registry.entries["simulators"]:
        known = ", ".join(registry.names("simulators")) or "none"
        hint = " (install btuf-pybullet: pip install btuf-pybullet)" if simulator == "pybullet" else ""
        raise BtufError(
            f"unknown simulator {simulator!r}{hint}; installed simulators: {known} "
            "(`--simulator null` dry-runs a tree's logic)"
        )
    entry = registry.find("simulators", simulator)
    factory = resolve_factory(entry.record.factory if entry.record else entry.factory, f"simulator {simulator!r}")
    try:
        return factory(gui=gui)
    except BtufError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise SimulatorError(f"simulator {simulator!r} failed to start: {type(exc).__name__}: {exc}") from None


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
            print("btuf: warning: this simulator cannot take snapshots; --snapshot ignored", file=sys.stderr)
        return
    folder.mkdir(parents=True, exist_ok=True)
    try:
        take(str(folder / name))
    except Exception as exc:  # noqa: BLE001 - a picture is never worth a failed run
        if not warned:
            warned.append(True)
            print(f"btuf: warning: snapshot {name} failed: {type(exc).__name__}: {exc}", file=sys.stderr)


def episode(spec: Spec, seed: int, registry, sim, plan, live=None, index: int | None = None,
            should_stop=None) -> dict:
    """Reset the world with ``seed``, build the tree and run it ``spec.repeat`` times."""
    import py_trees

    from . import compile as compiler
    from . import engine, suggest, store

    tree = store.loads(spec.tree_text, spec.tree_where)
    folder = None
    if spec.snapshot:
        folder = Path(spec.snapshot) / (f"seed-{seed}" if spec.snapshot_per_episode else "")
    warned: list = []
    py_trees.blackboard.Blackboard.clear()
    try:
        sim.reset(spec.scene, seed)
    except BtufError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise SimulatorError(f"the simulator failed in reset(): {type(exc).__name__}: {exc}") from None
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
    runs = []
    trace: list = []
    for number in range(spec.repeat):
        if number:
            compiler.reset(compiled)
        tracker = engine.Tracker()
        if live is not None:
            live.attach(compiled, tracker)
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
                pace=spec.pace,
                should_stop=should_stop,
            )
        except BaseException:
            try:
                compiled.root.stop(py_trees.common.Status.INVALID)
            except Exception:  # noqa: BLE001
                pass
            raise
        if spec.trace:
            extra = {}
            if index is not None:
                extra["episode"] = index
            if spec.repeat > 1:
                extra["run"] = number
            trace.extend(tracker.lines(compiled, extra or None))
        data = result.as_dict()
        advice = suggest.suggest(tree, spec.tree_where, registry, spec.simulator, result.failure,
                                 (*spec.run_options, "--seed", str(seed)))
        data["suggestions"] = [command for command, _ in advice]
        data["hints"] = [why for _, why in advice]
        data["facts"] = dict(result.failure.facts) if result.failure else {}
        data["tracebacks"] = [tb for _, _, tb in result.errors]
        if spec.repeat > 1:
            data = {"run": number, **data}
        runs.append(data)
        if result.stopped == "interrupted":
            break
    _snapshot(sim, folder, "end.png", warned)
    summary = combine(runs) if spec.repeat > 1 else dict(runs[0])
    summary = {"seed": seed, **summary}
    if callable(getattr(sim, "state", None)):  # optional: the world as the run left it
        try:
            summary["world"] = sim.state()
        except Exception as exc:  # noqa: BLE001 - a report detail is never worth a failed run
            summary["world"] = {"error": f"{type(exc).__name__}: {exc}"}
    if spec.repeat > 1:
        summary["runs"] = runs
    summary["trace"] = trace
    return summary


def combine(runs: list[dict]) -> dict:
    """One result for several runs: SUCCESS when every run succeeded; the first failure's details."""
    failed = next((r for r in runs if r["result"] != "SUCCESS"), None)
    first = failed or runs[-1]
    return {
        "result": "FAILURE" if failed else "SUCCESS",
        "ticks": sum(r["ticks"] for r in runs),
        "sim_time": round(sum(r["sim_time"] for r in runs), 6),
        "wall_time": round(sum(r["wall_time"] for r in runs), 6),
        "failed_node": first["failed_node"] if failed else None,
        "reason": first["reason"] if failed else None,
        "stopped": next((r["stopped"] for r in runs if r.get("stopped")), None),
        "errors": [e for r in runs for e in r["errors"]],
        "suggestions": first["suggestions"] if failed else [],
        "hints": first["hints"] if failed else [],
        "facts": first.get("facts", {}) if failed else {},
        "tracebacks": [t for r in runs for t in r.get("tracebacks", [])],
    }


# --- worker processes -----------------------------------------------------------

_WORKER: dict = {}


def _worker_init(spec_dict: dict, stop) -> None:
    # Each worker builds its own registry and world once and reuses them for its episodes.
    _WORKER["spec"] = Spec(**spec_dict)
    _WORKER["stop"] = stop


def _worker_episode(seed: int, index: int) -> dict:
    from . import compile as compiler
    from . import store
    from .plugins import load_registry

    spec: Spec = _WORKER["spec"]
    stop = _WORKER["stop"]
    if stop.is_set():
        return {"seed": seed, "skipped": True}
    try:
        if "registry" not in _WORKER:
            registry = load_registry(spec.no_plugins)
            tree = store.loads(spec.tree_text, spec.tree_where)
            _WORKER["registry"] = registry
            _WORKER["plan"] = compiler.plan(tree, registry, spec.simulator)
            _WORKER["sim"] = make_world(registry, spec.simulator, False)
        return episode(spec, seed, _WORKER["registry"], _WORKER["sim"], _WORKER["plan"], index=index,
                       should_stop=stop.is_set)
    except BtufError as exc:
        return {"seed": seed, "error": str(exc), "code": exc.code}
    except Exception as exc:  # noqa: BLE001
        import traceback

        return {"seed": seed, "error": f"internal error: {type(exc).__name__}: {exc}", "code": INTERNAL,
                "traceback": traceback.format_exc()}


class WorkerDied(SimulatorError):
    """A worker process ended without a result (exit 3); ``results`` holds the episodes
    that finished, so their trace is still written."""

    def __init__(self, message: str, results: list[dict]):
        super().__init__(message)
        self.results = results


def run_parallel(spec: Spec, seeds: list[int], jobs: int, on_done=None) -> tuple[list[dict], bool]:
    """Episodes in ``jobs`` worker processes (spawned: no state is shared with this one).

    Returns the results in seed order and whether the run was interrupted (Ctrl-C): then
    pending episodes are cancelled, running ones are stopped (SIGINT) and what they
    report is kept.
    """
    import multiprocessing
    import signal
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context("spawn")
    results: dict[int, dict] = {}
    interrupted = False
    stop = context.Event()
    # Workers start with Ctrl-C ignored (an ignored signal stays ignored in a spawned
    # process): a SIGINT to the whole process group then reaches only this process,
    # which stops the workers through ``stop``. A worker hit by SIGINT in the middle of
    # the pool's bookkeeping could otherwise hang the pool.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_worker_init,
                                   initargs=(asdict(spec), stop))
        futures = {pool.submit(_worker_episode, seed, i): seed for i, seed in enumerate(seeds)}
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        for future in as_completed(futures):
            data = future.result()
            if "error" in data:
                raise BtufError(f"episode with seed {data['seed']}: {data['error']}", data.get("code", INTERNAL))
            results[futures[future]] = data
            if on_done is not None:
                on_done(data)
            if data.get("stopped") == "interrupted":
                raise KeyboardInterrupt
    except BrokenProcessPool:
        stop.set()
        done = [results[seed] for seed in seeds if seed in results]
        raise WorkerDied(
            f"a worker process died (killed by the system? out of memory?) after {len(done)} of "
            f"{len(seeds)} episodes; the finished ones are in the trace", done
        ) from None
    except KeyboardInterrupt:
        interrupted = True
        stop.set()  # running episodes end as interrupted within 64 ticks (engine.run's should_stop)
        for future in futures:
            future.cancel()
        for future, seed in futures.items():
            if future.cancelled() or seed in results:
                continue
            try:
                data = future.result(timeout=30)
            except BaseException:  # noqa: BLE001 - a worker killed by the interrupt
                continue
            if "error" not in data and not data.get("skipped"):
                results[seed] = data
    except BaseException:
        stop.set()
        for future in futures:
            future.cancel()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return [results[seed] for seed in seeds if seed in results], interrupted
