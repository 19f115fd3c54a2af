"""The README's promises: its tour runs as written, and CI runs the test command it gives."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

from btuf_testing import btuf_executable

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def block_after(heading: str) -> str:
    section = README.split(heading, 1)[1]
    return re.search(r"```sh\n(.*?)```", section, re.S).group(1)


def test_setup_commands_and_ci_agree():
    setup = block_after("## Set-up")
    commands = [line.split("#")[0].strip() for line in setup.splitlines() if line.strip()]
    assert commands == ["make demo", "make test"]
    assert "make test" in (ROOT / ".ci" / "run").read_text()


@pytest.mark.slow
def test_the_tour_runs_as_written(tmp_path):
    """In an empty folder, as a newcomer types it."""
    script = "set -e\n" + block_after("## A tour")
    env = dict(os.environ, PATH=f"{Path(btuf_executable()).parent}:{os.environ['PATH']}")
    proc = subprocess.run(["bash", "-c", script], cwd=tmp_path, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "SUCCESS" in proc.stderr
    assert (tmp_path / "trees" / "pick.png").read_bytes()[:4] == b"\x89PNG"
