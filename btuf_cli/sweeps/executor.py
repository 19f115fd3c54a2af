"""Where a sweep's episodes run: in this process (``--jobs 1``), in worker processes
(``--jobs N``) or as Ray tasks (``--executor ray``). Every worker builds its registry
and world once and runs many episodes in it (``episodes.worker_init``/``worker_episode``:
the same code everywhere), so every executor gives the same results for the same tasks.
"""

from __future__ import annotations

import contextlib
import threading
from typing import Iterable

from btuf_cli.children import SAFE_PATH
from btuf_cli.errors import INTERNAL, BtufError

RAY_INSTALL = "pip install 'btuf-cli[ray]'"


def run(specs: list, tasks: Iterable[tuple], count: int, jobs: int, on_done, executor: str = "local",
        address: str | None = None) -> bool:
    """Run the ``count`` ``tasks`` (``worker_episode``'s, read one by one as they are
    needed: never all at once), calling ``on_done(result, task number)`` as each ends;
    returns whether Ctrl-C stopped it. ``address``: Ray's cluster, as ``ray_address``
    resolves it."""
    if not count:
        return False
    if executor == "ray":
        return _ray(specs, tasks, jobs, on_done, address)
    if jobs > 1:
        from btuf_cli.running.episodes import run_tasks

        return run_tasks(specs, tasks, jobs, on_done, count)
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


#: The start of an HTTP/2 connection (RFC 9113, 3.4) and an empty SETTINGS frame: Ray's
#: cluster and its client server speak gRPC, so they answer with a SETTINGS frame.
_HTTP2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
_SETTINGS = 0x04
ANSWER_WAIT = 5.0  # s a peer may stay silent before it is left to Ray


def check_reachable(address: str) -> None:
    """Exit 2 at once when a cluster's ``HOST:PORT`` (or ``ray://HOST:PORT``) takes no
    connection, or answers but not in gRPC's HTTP/2 (a web server, say). Ray itself
    retries such an address without end, logging as it goes, and Ctrl-C cannot stop it
    there. A peer that stays silent is left to Ray: it may be a cluster slow to answer."""
    import socket

    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        return  # "auto", "local" or a form Ray resolves itself
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=5) as peer:
            answer = _first_answer(peer)
    except OSError as exc:
        raise BtufError(f"--executor ray: cannot reach Ray at {address}: {exc.strerror or exc}") from None
    if answer is not None and not _is_settings(answer):
        said = answer.decode("ascii", "replace").strip().split("\n")[0][:60].strip()
        raise BtufError(f"--executor ray: {address} is not a Ray cluster: "
                        + (f"it answered {said!r}" if said else "it closed the connection"))


def _is_settings(answer: bytes) -> bool:
    """Whether ``answer`` starts with the header of an HTTP/2 SETTINGS frame."""
    return len(answer) >= 9 and answer[3] == _SETTINGS


def _first_answer(peer) -> bytes | None:
    """The first bytes a peer sends after the HTTP/2 greeting (a frame header, or the start
    of another protocol's first line), b"" when it closes the connection, None when it
    says nothing for ``ANSWER_WAIT`` seconds."""
    import socket

    peer.sendall(_HTTP2_HELLO)
    peer.settimeout(ANSWER_WAIT)
    answer = b""
    try:
        while len(answer) < 9:
            chunk = peer.recv(9 - len(answer))
            if not chunk:
                break
            answer += chunk
        if answer and not _is_settings(answer):  # not HTTP/2: the rest of its first line
            peer.settimeout(0.5)
            answer += peer.recv(80)
    except socket.timeout:
        return answer or None
    except ConnectionResetError:
        pass
    return answer


def _ray(specs, tasks, jobs, on_done, address) -> bool:
    with ray_session(address, jobs) as ray:
        return _ray_tasks(ray, specs, iter(enumerate(tasks)), jobs, on_done)


@contextlib.contextmanager
def ray_session(address: str, jobs: int):
    """Ray, connected to the cluster ``address`` (``ray_address``'s) for as long as the
    block runs, and shut down quietly after it: exit 2 for a cluster that is not there."""
    import os
    import sys

    from btuf_cli.children import empty_folder, safe_python_children

    ray = ray_module()
    local = address == "local"
    check_reachable(address)
    if local:  # its workers at the priority of --jobs workers, not Ray's nice 15 (RAY_worker_niceness)
        os.environ.setdefault("RAY_worker_niceness", "0")
    # Ray puts the driver's current folder on its workers' module path: it is started in
    # an empty folder of its own, and its workers keep their own folder off that path.
    with empty_folder() as folder, safe_python_children():
        try:
            with contextlib.chdir(folder):
                ray.init(address=address, num_cpus=jobs if local else None, include_dashboard=False,
                         log_to_driver=False, logging_level="ERROR", configure_logging=True,
                         runtime_env={"env_vars": {SAFE_PATH: "1"}})
        except Exception as exc:  # noqa: BLE001 - a cluster that is not there is bad input
            raise BtufError(f"--executor ray: cannot start or reach Ray{'' if local else ' at ' + address}: "
                            f"{type(exc).__name__}: {exc}") from None
        try:
            yield ray
        finally:
            sys.stdout.flush()
            with open(os.devnull, "w") as quiet:
                saved = sys.stderr
                sys.stderr = quiet
                try:
                    ray.shutdown()
                finally:
                    sys.stderr = saved


def _ray_tasks(ray, specs, numbered, jobs, on_done) -> bool:
    """Hand the tasks to Ray, at most ``jobs`` at once; whether Ctrl-C stopped it."""
    from dataclasses import asdict

    running: list = []
    try:
        remote = ray.remote(num_cpus=1)(ray_episode)
        plain = ray.put([asdict(s) for s in specs])  # sent to the cluster once, not with each task
        while True:
            while len(running) < jobs:  # at most `jobs` episodes at once
                item = next(numbered, None)
                if item is None:
                    break
                running.append(remote.remote(plain, *item))
            if not running:
                return False
            ready, _ = ray.wait(running, num_returns=1)
            running.remove(ready[0])
            n, data = ray.get(ready[0])
            on_done(_checked(data), n)
    except KeyboardInterrupt:
        # The episodes still running end with this driver: Ray stops a job's tasks when its
        # driver leaves. (Cancelling them here raced with their completion: Ray's core
        # worker aborted, and its agents outlived the cluster.)
        return True
    except ray.exceptions.RayError as exc:
        from btuf_cli.errors import SimulatorError

        raise SimulatorError(f"a Ray worker failed: {type(exc).__name__}: {str(exc).splitlines()[0]}") from None
