"""Fresh virtual environments with btuf and plugins installed from wheels, not editable,
for the tests that install plugins the way a user does.

To avoid downloading btuf's dependencies, a new environment borrows the running
environment's installed packages through a ``.pth`` file pointing at a folder of
symlinks, leaving out btuf itself and every distribution that declares ``btuf`` entry
points (so plugins installed for development here do not leak into the test).
``--system-site-packages`` would not do: it exposes the base interpreter's packages,
not those of the virtual environment pytest runs in.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PLUGINS = REPO / "plugins"
#: btuf's own dependencies; the PyBullet world adds pybullet and numpy.
DEPENDENCIES = ("typer", "rich", "pluggy", "tomli_w", "py_trees", "defusedxml")
IGNORE = shutil.ignore_patterns("build", "dist", "*.egg-info", "__pycache__", ".*")


def check(proc: subprocess.CompletedProcess, what: str) -> subprocess.CompletedProcess:
    assert proc.returncode == 0, f"{what} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return proc


def build_wheel(source: Path, out: Path) -> Path:
    """A wheel of a copy of ``source``, without build isolation when the installed setuptools
    can, otherwise isolated (pip fetches the backend). Setuptools' deprecation warnings fail
    the test: they are what a user of the wheel's source would see."""
    copy = out / "src" / source.name
    shutil.copytree(source, copy, ignore=IGNORE)
    for isolation in (["--no-isolation"], []):
        proc = subprocess.run(
            [sys.executable, "-m", "build", "--wheel", *isolation, "--outdir", str(out), str(copy)],
            capture_output=True, text=True, timeout=300,
        )
        wheels = sorted(out.glob("*.whl"))
        if proc.returncode == 0 and wheels:
            log = proc.stdout + proc.stderr
            assert "deprecat" not in log.lower(), log[-3000:]
            return wheels[-1]
    pytest.fail(f"cannot build a wheel of {source.name}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")


def btuf_source(out: Path) -> Path:
    """btuf-cli's distribution alone (the repository also holds plugins, trees, tests)."""
    src = out / "btuf-cli"
    src.mkdir(parents=True)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    shutil.copytree(REPO / "btuf_cli", src / "btuf_cli", ignore=IGNORE)
    return src


def _borrowed_packages(target: Path, modules) -> Path:
    """A folder of symlinks to the packages btuf needs, minus btuf and any btuf plugin."""
    target.mkdir()
    folders = []
    for name in modules:
        module = __import__(name)
        folder = Path(module.__file__).resolve().parent.parent
        if folder not in folders:
            folders.append(folder)
    for folder in folders:
        for item in sorted(folder.iterdir()):
            lowered = item.name.lower()
            if lowered.startswith(("btuf", "__editable__", "__pycache__")) or lowered.endswith(".pth"):
                continue
            if lowered.endswith((".dist-info", ".egg-info")):
                eps = item / "entry_points.txt"
                if eps.is_file() and "[btuf]" in eps.read_text(encoding="utf-8", errors="replace"):
                    continue
            if not (target / item.name).exists():
                os.symlink(item, target / item.name)
    return target


def fresh_env(base: Path, wheels, modules=DEPENDENCIES) -> dict:
    """A virtual environment under ``base`` with ``wheels`` installed (no dependencies
    fetched: ``modules`` are borrowed). Returns its python, btuf, site folder, a work
    folder and ``run(*args)`` (in the work folder, with its own btuf cache)."""
    home = base / "venv"
    venv.EnvBuilder(with_pip=True).create(home)
    python = home / "bin" / "python"
    site = Path(check(subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True,
    ), "finding site-packages").stdout.strip())
    deps = _borrowed_packages(base / "borrowed", modules)
    (site / "_btuf_test_borrowed.pth").write_text(f"{deps}\n", encoding="utf-8")

    environ = {k: v for k, v in os.environ.items()
               if not k.startswith("BTUF_") and k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    environ.update(
        PATH=f"{home / 'bin'}{os.pathsep}{environ.get('PATH', '')}",
        VIRTUAL_ENV=str(home),
        BTUF_CACHE_DIR=str(base / "cache"),
        PIP_DISABLE_PIP_VERSION_CHECK="1",
        COLUMNS="200",
    )
    work = base / "work"
    work.mkdir()

    def run(*args, extra_env=None, timeout=180, folder=None):
        """``args`` in the work folder (or its subfolder ``folder``)."""
        return subprocess.run(
            [str(a) for a in args], cwd=work / (folder or ""), env={**environ, **(extra_env or {})},
            capture_output=True, text=True, timeout=timeout,
        )

    for wheel in wheels:
        check(run(python, "-m", "pip", "install", "--no-deps", "--no-index", wheel), f"installing {wheel.name}")
    return {"python": python, "btuf": home / "bin" / "btuf", "run": run, "work": work, "site": site}
