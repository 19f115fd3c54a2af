"""`btuf run --gui` opens PyBullet's window (under a virtual X server here) and keeps stdout clean."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from btuf_testing import btuf_executable

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs xvfb-run (Debian package xvfb)"),
]


def test_gui_run_in_a_window_keeps_stdout_for_json(tmp_path, btuf):
    btuf("new", "t.toml", check=0)
    btuf("add-action", "t.toml", "FreeArmFromUnderneathTable", check=0)
    proc = subprocess.run(
        ["xvfb-run", "-a", "-s", "-screen 0 800x600x24", btuf_executable(), "run", "t.toml", "--gui", "--max-ticks", "15", "--json"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 1, proc.stderr[-2000:]  # stopped by --max-ticks: a failed run
    data = json.loads(proc.stdout)  # PyBullet's window chatter went to stderr
    assert data["ticks"] == 15 and data["stopped"] == "max-ticks"
    assert data["wall_time"] >= 0.9 * data["sim_time"]  # paced to real time


def test_gui_without_display_is_a_clear_error(tmp_path, btuf, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    btuf("new", "t.toml", check=0)
    proc = btuf("run", "t.toml", "--gui")
    assert proc.returncode == 2 and "DISPLAY" in proc.stderr and "Traceback" not in proc.stderr
