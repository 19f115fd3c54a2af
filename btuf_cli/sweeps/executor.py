"""Where a sweep's episodes run: in this process (``--jobs 1``), in worker processes
(``--jobs N``) or as Ray tasks (``--executor ray``). Every worker builds its registry
and world once and runs many episodes in it (``episodes.worker_init``/``worker_episode``:
the same code everywhere), so every executor gives the same results for the same tasks.
"""

from __future__ import annotations

import threading

from btuf_cli.errors import INTERNAL, BtufError

RAY_INSTALL = "pip install 'btuf-cli[ray]'"


def run(specs: list, tasks: list[tuple], jobs: int, on_done, executor: str = "local",
        address: str | None = None) -> bool:
    """Run ``tasks`` (``worker_episode``'s), calling ``on_done(result, task number)`` as
    each ends; returns whether Ctrl-C stopped it. ``address``: Ray's cluster, as
    ``ray_address`` resolves it."""
    if not tasks:
        return False
    if executor == "ray":
        return _ray(specs, tasks, jobs, on_done, address)
    if jobs > 1:
        from btuf_cli.running.episodes import run_tasks

        return run_tasks(specs, tasks, jobs, on_done)[1]
    return _here(specs, tasks, on_done)


def _checked(data: dict) -> dict:
    if "error" in data:
        raise BtufError(f"episode with seed {data['seed']}: {data['error']}", data.get("code", INTERNAL),
                        data.get("traceback"))
    return data


def _here(specs, tasks, on_done) -> bool:
    from dataclasses import asdict

    from btuf_cli.running import episodes

    episodes.worker_init([asdict(s) for s in specs], threading.Event())
    try:
        for n, task in enumerate(tasks):
            data = _checked(episodes.worker_episode(task))
            on_done(data, n)
            if data.get("stopped") == "interrupted":
                return True
    except KeyboardInterrupt:
        return True
    finally:
        episodes.worker_close()
    return False


def ray_module():
    """Ray, or exit 2 with the install command."""
    try:
        import ray
    except ImportError:
        raise BtufError(f"--executor ray needs Ray, which is not installed: {RAY_INSTALL}") from None
    return ray


class _Never:
    """A stop flag no one sets (Ray tasks end with the driver that gave them)."""

    @staticmethod
    def is_set() -> bool:
        return False


_RAY_WORLD = {"specs": None}  # the trees this Ray worker process holds a world for


def ray_episode(specs: list[dict], n: int, task: tuple) -> tuple[int, dict]:
    """One episode as a Ray task. Ray reuses its worker processes for tasks, so each
    process builds its registry and world at its first episode and keeps them for the
    sweep's later ones: the pool Ray starts with the cluster runs the episodes, with no
    process of btuf's own to start."""
    from btuf_cli.running import episodes

    if _RAY_WORLD["specs"] != specs:
        episodes.worker_close()
        episodes.worker_init(specs, _Never())
        _RAY_WORLD["specs"] = specs
    return n, episodes.worker_episode(task)


def ray_address(address: str | None) -> str:
    """The cluster a Ray sweep uses: ``--address``, else ``RAY_ADDRESS`` (where every Ray
    program looks), else ``"local"``: a new cluster for this command alone, even where
    ``ray start`` left one running (Ray's bare ``ray.init()`` would join that one and then
    refuse the CPU count)."""
    import os

    return address or os.environ.get("RAY_ADDRESS") or "local"


def check_reachable(address: str) -> None:
    """Exit 2 at once when a cluster's ``HOST:PORT`` (or ``ray://HOST:PORT``) takes no
    connection: Ray itself retries such an address for minutes, logging as it goes."""
    import socket

    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        return  # "auto", "local" or a form Ray resolves itself
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5).close()
    except OSError as exc:
        raise BtufError(f"--executor ray: cannot reach Ray at {address}: {exc.strerror or exc}") from None


def _ray(specs, tasks, jobs, on_done, address) -> bool:
    import os
    import sys
    from dataclasses import asdict

    ray = ray_module()
    local = address == "local"
    check_reachable(address)
    if local:  # its workers at the priority of --jobs workers, not Ray's nice 15 (RAY_worker_niceness)
        os.environ.setdefault("RAY_worker_niceness", "0")
    try:
        ray.init(address=address, num_cpus=jobs if local else None, include_dashboard=False,
                 log_to_driver=False, logging_level="ERROR", configure_logging=True)
    except Exception as exc:  # noqa: BLE001 - a cluster that is not there is bad input
        raise BtufError(f"--executor ray: cannot start or reach Ray{'' if local else ' at ' + address}: "
                        f"{type(exc).__name__}: {exc}") from None
    interrupted = False
    running: list = []
    try:
        remote = ray.remote(num_cpus=1)(ray_episode)
        plain = ray.put([asdict(s) for s in specs])  # sent to the cluster once, not with each task
        queue = list(enumerate(tasks))
        queue.reverse()
        while queue or running:
            while queue and len(running) < jobs:  # at most `jobs` episodes at once
                n, task = queue.pop()
                running.append(remote.remote(plain, n, task))
            ready, _ = ray.wait(running, num_returns=1)
            running.remove(ready[0])
            n, data = ray.get(ready[0])
            on_done(_checked(data), n)
    except KeyboardInterrupt:
        # The episodes still running end with this driver: Ray stops a job's tasks when its
        # driver leaves. (Cancelling them here raced with their completion: Ray's core
        # worker aborted, and its agents outlived the cluster.)
        interrupted = True
    except ray.exceptions.RayError as exc:
        from btuf_cli.errors import SimulatorError

        raise SimulatorError(f"a Ray worker failed: {type(exc).__name__}: {str(exc).splitlines()[0]}") from None
    finally:
        sys.stdout.flush()
        with open(os.devnull, "w") as quiet:
            saved = sys.stderr
            sys.stderr = quiet
            try:
                ray.shutdown()
            finally:
                sys.stderr = saved
    return interrupted
