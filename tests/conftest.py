"""Shared fixtures: every test gets its own registry cache and no inherited btuf settings."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest

from btuf_testing import btuf_executable

ROOT = Path(__file__).resolve().parent.parent

# A suite started in the background of a non-interactive shell inherits SIGINT ignored, and
# so would every btuf it starts, so the Ctrl-C tests would wait in vain. Caught here, it is
# back to the default in each child (exec resets a caught signal, not an ignored one).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_collection_modifyitems(items):
    """Each worker of `make test` (``-n 2``) builds the module-scoped fixtures it uses: a
    ``make demo``, a plugin installed, a PyBullet world. So the tests of a module that uses
    one share a worker (``--dist loadgroup`` in pyproject.toml) and the fixture is built once."""
    for item in items:
        definitions = getattr(item, "_fixtureinfo", None)
        definitions = definitions.name2fixturedefs.values() if definitions else ()
        if any(d.scope == "module" for defs in definitions for d in defs):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


@pytest.fixture(autouse=True)
def _isolated_env(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("BTUF_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
    for name in ("BTUF_NO_PLUGINS", "BTUF_DISABLE_PLUGINS", "BTUF_RENDER", "BTUF_DEBUG", "BTUF_TRACE_HOOKS", "BTUF_SKILLS_PATH",
                 "RAY_ADDRESS"):  # a sweep test starts its own local Ray cluster
        monkeypatch.delenv(name, raising=False)


@pytest.fixture
def btuf(tmp_path):
    """Run the installed ``btuf`` in a subprocess inside tmp_path."""

    def run(*args, check=None, env=None, input=None, cwd=None):
        full_env = dict(os.environ)
        full_env.update(env or {})
        proc = subprocess.run(
            [btuf_executable(), *map(str, args)],
            cwd=cwd or tmp_path,
            capture_output=True,
            text=True,
            env=full_env,
            input=input,
        )
        if check is not None:
            assert proc.returncode == check, (proc.returncode, proc.stdout, proc.stderr)
        return proc

    return run
