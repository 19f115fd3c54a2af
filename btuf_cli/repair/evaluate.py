"""How well a tree does over planned episodes: its goal rate, with a 95% interval.

An episode counts when the tree succeeded and, where it has goal conditions, its goal
held after every run (``goal_met``); with ``--repeat K`` every run after the first must
also find the job done and succeed at its first tick, as a tree with a goal condition
does in the world its last run left (the thesis's subtask 3). Episodes run through the
sweep's machinery (``episodes.worker_episode``): in this process, in worker processes
kept for the whole repair, or as Ray tasks, and each worker keeps its world from tree
to tree. A tree stops early once even all-successes in its remaining episodes could
not beat ``beat``; which tree is better depends only on the set of episode results,
never on the order workers return them.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import asdict, dataclass, field

from btuf_cli.errors import INTERNAL, BtufError
from btuf_cli.running.episodes import Spec

#: Tasks handed to the workers ahead of their turn, per worker (as a sweep does).
AHEAD = 2


def counts(data: dict, has_goal: bool) -> bool:
    """Whether an episode's result counts towards the goal rate (see the module docstring)."""
    if data["result"] != "SUCCESS" or (has_goal and data.get("goal_met") is not True):
        return False
    return all(run["ticks"] <= 1 for run in data.get("runs", [])[1:])


@dataclass
class Score:
    """A tree over ``planned`` episodes: the results it got (by seed), and whether it
    stopped early, unable to beat what it was measured against."""

    planned: int
    results: dict = field(default_factory=dict)  # seed: the episode's brief result
    stopped: bool = False

    @property
    def successes(self) -> int:
        return sum(r["ok"] for r in self.results.values())

    @property
    def rate(self) -> float:
        return self.successes / self.planned

    def hopeless(self, beat: int | None) -> bool:
        """Whether even all-successes in the episodes still to come could not beat ``beat``."""
        return beat is not None and self.successes + self.planned - len(self.results) <= beat

    def failed(self) -> list[dict]:
        """The failed episodes, by seed."""
        return [self.results[s] for s in sorted(self.results) if not self.results[s]["ok"]]


def brief(data: dict, has_goal: bool) -> dict:
    """What a repair keeps of an episode."""
    return {"seed": data["seed"], "ok": counts(data, has_goal), "result": data["result"],
            "failed_node": data.get("failed_node"), "reason": data.get("reason"),
            "suggestions": data.get("suggestions", []), "wall_time": data.get("wall_time", 0.0)}


def _checked(data: dict) -> dict:
    if "error" in data:
        raise BtufError(f"episode with seed {data['seed']}: {data['error']}", data.get("code", INTERNAL),
                        data.get("traceback"))
    return data


def _episode(spec: dict, task: tuple) -> dict:
    """One episode of the tree ``spec`` in a worker (any executor's)."""
    from btuf_cli.running import episodes

    return episodes.worker_episode((episodes.worker_add(spec), *task))


def _ray_episode(spec: dict, task: tuple) -> dict:
    """One episode as a Ray task: the worker process starts its world at its first."""
    from btuf_cli.running import episodes
    from btuf_cli.sweeps.executor import _Never

    if "stop" not in episodes._WORKER:
        episodes.worker_init([], _Never())
    return _episode(spec, task)


class Evaluator:
    """Runs trees over episodes for one repair (a context manager: it holds the workers)."""

    def __init__(self, base: Spec, overrides, has_goal, jobs: int = 1, executor: str = "local",
                 address: str | None = None):
        self.base, self.overrides, self.has_goal = base, overrides, has_goal
        self.jobs, self.executor, self.address = jobs, executor, address
        self.episodes = 0  # episodes run, all trees together
        self.busy = 0.0  # seconds spent running episodes
        self._stack = contextlib.ExitStack()
        self._backend = None

    def __enter__(self):
        if self.executor == "ray":
            self._backend = _Ray(self._stack, self.address, self.jobs)
        elif self.jobs > 1:
            self._backend = _Pool(self._stack, self.jobs)
        else:
            self._backend = _Here(self._stack)
        return self

    def __exit__(self, *exc):
        return self._stack.__exit__(*exc)

    def score(self, text: str, seeds: list[int], beat: int | None = None) -> Score:
        """The tree ``text`` over the episodes of ``seeds``; stops once it cannot beat
        ``beat`` successes (None: every episode runs)."""
        from dataclasses import replace

        spec = asdict(replace(self.base, tree_text=text))
        has_goal = self.has_goal(text)
        score = Score(len(seeds))
        tasks = [(seed, index, self.overrides(seed)) for index, seed in enumerate(seeds)]
        start = time.perf_counter()
        try:
            for data in self._backend.results(spec, tasks, lambda: score.hopeless(beat)):
                score.results[data["seed"]] = brief(_checked(data), has_goal)
                self.episodes += 1
        finally:
            self.busy += time.perf_counter() - start
        score.stopped = len(score.results) < score.planned
        return score


class _Here:
    """Episodes one after another in this process (``--jobs 1``)."""

    def __init__(self, stack):
        import threading

        from btuf_cli.running import episodes

        episodes.worker_init([], threading.Event())
        stack.callback(episodes.worker_close)

    def results(self, spec, tasks, hopeless):
        for task in tasks:
            if hopeless():
                return
            data = _episode(spec, task)
            if data.get("stopped") == "interrupted":
                raise KeyboardInterrupt
            yield data


class _Pool:
    """Worker processes (spawned) kept for the whole repair; each starts its world once."""

    def __init__(self, stack, jobs: int):
        import multiprocessing
        import signal
        from concurrent.futures import ProcessPoolExecutor

        from btuf_cli.children import safe_python_children
        from btuf_cli.running import episodes

        stack.enter_context(safe_python_children())
        context = multiprocessing.get_context("spawn")
        self.jobs, self.stop = jobs, context.Event()
        # Workers ignore Ctrl-C (as a sweep's do): this process stops them through ``stop``.
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            self.pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=episodes.worker_init,
                                            initargs=([], self.stop))
            for _ in range(jobs):  # every worker now, while Ctrl-C is ignored
                self.pool.submit(int)
        finally:
            signal.signal(signal.SIGINT, previous)
        stack.callback(self.pool.shutdown, wait=True, cancel_futures=True)

    def results(self, spec, tasks, hopeless):
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        from btuf_cli.running.episodes import WorkerDied

        waiting, pending = iter(tasks), {}
        try:
            while True:
                while len(pending) < self.jobs * AHEAD and (task := next(waiting, None)) is not None:
                    pending[self.pool.submit(_episode, spec, task)] = task[1]
                if not pending:
                    return
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=pending.get):
                    del pending[future]
                    yield future.result()
                    if hopeless():
                        return
        except BrokenProcessPool:
            raise WorkerDied("a worker process died (killed by the system? out of memory?)") from None
        finally:
            if pending:  # stopped early or interrupted: the running episodes end at once, unused
                self.stop.set()
                for future in pending:
                    future.cancel()
                wait(pending)
                self.stop.clear()


class _Ray:
    """Ray tasks, at most ``jobs`` at once, on one cluster for the whole repair."""

    def __init__(self, stack, address: str, jobs: int):
        from btuf_cli.sweeps import executor

        self.ray = stack.enter_context(executor.ray_session(address, jobs))
        self.jobs = jobs
        self.remote = self.ray.remote(num_cpus=1)(_ray_episode)

    def results(self, spec, tasks, hopeless):
        ray = self.ray
        waiting, running = iter(tasks), {}
        shared = ray.put(spec)
        try:
            while True:
                while len(running) < self.jobs and (task := next(waiting, None)) is not None:
                    running[self.remote.remote(shared, task)] = task[1]
                if not running:
                    return
                ready, _ = ray.wait(list(running), num_returns=1)
                del running[ready[0]]
                yield ray.get(ready[0])
                if hopeless():
                    ray.wait(list(running), num_returns=len(running))  # their results go unused
                    return
        except ray.exceptions.RayError as exc:
            from btuf_cli.errors import SimulatorError

            raise SimulatorError(f"a Ray worker failed: {type(exc).__name__}: {str(exc).splitlines()[0]}") from None
