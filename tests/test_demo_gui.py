"""`btuf demo record` in PyBullet's window (under a virtual X server here): the window opens
with the keys on screen, the window's keyboard drives the hand (events injected where
PyBullet reports them, as a person's would be), and `enter` writes a valid demonstration."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from btuf_cli.learning import demo, keys

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs xvfb-run (Debian package xvfb)"),
]
ROOT = Path(__file__).resolve().parent.parent
XVFB = ["xvfb-run", "-a", "-s", "-screen 0 800x600x24"]

# `btuf demo record` as the console script runs it; PyBullet's keyboard answers with a
# person's key presses, one dict of {key code: state} per tick, and its text calls are counted.
PERSON = r"""
import json, sys
from btuf_pybullet.quiet_pybullet import p
W, SPACE, ENTER = ord("w"), ord(" "), p.B3G_RETURN
ticks = [{}] * 3 + [{SPACE: p.KEY_WAS_TRIGGERED | p.KEY_IS_DOWN}] + [{W: p.KEY_IS_DOWN}] * 30 + [{}] * 15
ticks += [{SPACE: p.KEY_WAS_TRIGGERED}, {ENTER: p.KEY_WAS_TRIGGERED}]
real_keys, real_text, seen = p.getKeyboardEvents, p.addUserDebugText, {"texts": [], "real": None}
def keyboard(physicsClientId=0):
    if seen["real"] is None:
        seen["real"] = isinstance(real_keys(physicsClientId=physicsClientId), dict)  # the window's own keyboard
    return ticks.pop(0)
def text(line, *args, **kwargs):
    item = real_text(line, *args, **kwargs)
    seen["texts"].append((line, item))
    return item
p.getKeyboardEvents, p.addUserDebugText = keyboard, text
sys.argv = ["btuf", "demo", "record", "d.jsonl", "--scene", "pick_place"]
from btuf_cli.cli import run
code = run()
print("SEEN " + json.dumps(seen), file=sys.stderr)
sys.exit(code)
"""


def test_the_window_shows_the_keys_and_its_keyboard_records_a_demonstration(tmp_path):
    proc = subprocess.run([*XVFB, sys.executable, "-c", PERSON], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout == "d.jsonl\n"  # the window's chatter went to stderr
    seen = json.loads(next(line for line in proc.stderr.splitlines() if line.startswith("SEEN "))[5:])
    assert seen["real"] is True
    lines = [line for line, _ in seen["texts"]]
    assert all(item >= 0 for _, item in seen["texts"])
    assert set(keys.help_lines()) <= set(lines) and "space: start recording" in lines
    assert any(line.startswith("RECORDING") for line in lines) and "recorded 46 samples (space: record again)" in lines
    shown = demo.read(tmp_path / "d.jsonl")
    assert len(shown.samples) == 46 and shown.header["source"] == "btuf demo record from the keyboard --seed 0"
    forward = shown.samples[-1].position[0] - shown.samples[0].position[0]
    assert 0.08 < forward < 0.11  # w held 30 ticks at 0.1 m/s, followed through the joints
    assert abs(shown.samples[-1].position[2] - shown.samples[0].position[2]) < 0.01
    assert shown.samples[-1].t - shown.samples[0].t == pytest.approx(45 / 30, abs=1e-6)


def test_a_key_script_drives_the_window_as_it_drives_the_headless_world(tmp_path):
    """--gui --keys: the script's key presses replace the keyboard, in the window; the
    demonstration is the one the same script records headless."""
    from btuf_testing import btuf_executable

    script = str(ROOT / "examples" / "reach.keys")
    common = ["demo", "record", "--scene", "pick_place", "--seed", "0", "--keys", script]
    window = subprocess.run([*XVFB, btuf_executable(), *common[:2], "w.jsonl", *common[2:], "--gui"], cwd=tmp_path,
                            capture_output=True, text=True, timeout=300)
    assert window.returncode == 0, window.stderr[-2000:]
    assert window.stdout == "w.jsonl\n"
    headless = subprocess.run([btuf_executable(), *common[:2], "h.jsonl", *common[2:]], cwd=tmp_path,
                              capture_output=True, text=True, timeout=300)
    assert headless.returncode == 0, headless.stderr[-2000:]
    shown, alone = demo.read(tmp_path / "w.jsonl"), demo.read(tmp_path / "h.jsonl")
    assert len(shown.samples) == len(alone.samples) > 100
    for a, b in zip(shown.samples, alone.samples):
        assert a.t == pytest.approx(b.t) and a.position == pytest.approx(b.position, abs=1e-6)
