"""A world file that this machine did not write is restored first in a child process.

Its simulator state is data from someone else: a crafted one can crash a simulator's
native code (PyBullet's restoreState) or make it hang. So before btuf restores it for real,
a child ``python -I`` (no environment variables, no user site, no current folder on its
path) started in ``/`` restores the same state in a fresh simulator of the same kind,
with a timeout. A child that dies by a signal, runs out of time or fails means a damaged
world file (exit 2). One that finishes saves the world it restored (``save()``), and btuf
restores that state, not the file's: a damaged state may crash native code in one
process and not in another, but the child's is one the simulator wrote itself.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile

from btuf_cli.errors import BtufError

#: Seconds the child may take: start Python, import the simulator, build the scene, restore.
TIMEOUT = 60.0

_CHILD = (
    "import json, sys\n"
    "job = json.loads(sys.stdin.read())\n"
    "sys.path[:0] = job['path']\n"
    "from btuf_cli.running import world_check\n"
    "sys.exit(world_check.child(job))\n"
)


def check(doc: dict, scene_path: str | None, where: str, no_plugins: bool = False) -> dict:
    """Restore ``doc``'s state in a child process: the state the child saved from the world
    it restored; BtufError when that does not end well."""
    with tempfile.TemporaryDirectory(prefix="btuf-world-check-") as folder:
        result = os.path.join(folder, "state.json")
        job = {"path": [p for p in sys.path if p], "simulator": doc["simulator"], "seed": doc["seed"],
               "scene": None if scene_path is None else os.path.abspath(scene_path), "state": doc["state"],
               "no_plugins": no_plugins, "result": result}
        with tempfile.TemporaryFile() as out:  # the simulator's own chatter, not read back
            try:
                proc = subprocess.run([sys.executable, "-I", "-c", _CHILD], input=json.dumps(job).encode(),
                                      stdout=out, stderr=subprocess.PIPE, cwd="/", timeout=TIMEOUT)
            except subprocess.TimeoutExpired:
                raise BtufError(f"damaged world file {where}: restoring its simulator state did not finish "
                                f"in {TIMEOUT:.0f} s") from None
            except OSError as exc:
                raise BtufError(f"damaged world file {where}: cannot start a process to check it: "
                                f"{exc.strerror}") from None
        if proc.returncode == 0:
            try:
                with open(result, encoding="utf-8") as saved:
                    return json.load(saved)
            except (OSError, ValueError):
                raise BtufError(f"damaged world file {where}: the test process saved no world") from None
    if proc.returncode < 0:
        name = signal.Signals(-proc.returncode).name if -proc.returncode in signal.valid_signals() else -proc.returncode
        raise BtufError(f"damaged world file {where}: restoring its simulator state crashed a test process "
                        f"({name})")
    lines = proc.stderr.decode("utf-8", "replace").strip().splitlines()
    said = lines[-1].removeprefix("btuf: error: ") if lines else f"exit {proc.returncode}"
    raise BtufError(f"damaged world file {where}: {said}")


def child(job: dict) -> int:
    """In the child: restore the state in a fresh simulator and save the world it made; 0
    when that worked."""
    from btuf_cli.errors import SimulatorError
    from btuf_cli.plugins.registry import load_registry
    from btuf_cli.running.episodes import close_world, make_world

    try:
        registry = load_registry(job["no_plugins"])
        sim = make_world(registry, job["simulator"], False, pictures=False)
        try:
            sim.restore(job["scene"], job["seed"], job["state"])
            with open(job["result"], "w", encoding="utf-8") as out:
                json.dump(sim.save(), out)
        finally:
            close_world(sim)
    except (BtufError, SimulatorError) as exc:
        print(f"btuf: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - any failure means the state does not restore
        print(f"btuf: error: the simulator failed in restore(): {type(exc).__name__}: {exc}".splitlines()[0],
              file=sys.stderr)
        return 3
    return 0
