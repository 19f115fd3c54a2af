"""The `demo` commands (a sub-app on btuf's app): record a demonstration by teleoperation,
and plot one against the movement primitive taught from it.

``record`` starts the simulator and ``show`` imports numpy and matplotlib, so both import
them inside the command.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Optional

import typer

from btuf_cli.commands.base import SCENE_OPTION, SEED_OPTION, command, command_group, simulator_output_to_stderr, state
from btuf_cli.errors import BtufError
from btuf_cli.text import say

demo_app = command_group(
    "demo", "Demonstrations: record one by teleoperating the robot (window or key script), plot one.")

DEMO = typer.Argument(..., help="The demonstration file (JSON Lines; see the README).", metavar="DEMO")


@command("record", on=demo_app)
def record_cmd(
    path: Path = DEMO,
    scene: Optional[str] = SCENE_OPTION,
    seed: int = SEED_OPTION,
    simulator: str = typer.Option("pybullet", "--simulator", help="The simulator to teleoperate in."),
    keys_file: Optional[Path] = typer.Option(None, "--keys", metavar="FILE", help="A key script (timed key "
                                             "presses, see the README): headless, unless --gui is given too."),
    gui: bool = typer.Option(False, "--gui", help="Open the window also when a key script drives the session."),
):
    """Record a demonstration: teleoperate the arm from the keyboard in the simulator's window
    (the window lists the keys), or play a key script; `enter` finishes and writes DEMO."""
    from btuf_cli.document import outputs, store
    from btuf_cli.learning import demo, keys, teleop

    script = None
    inputs = [(keys_file, "the key script")] if keys_file is not None else []
    outputs.refuse(path, "the demonstration", inputs + outputs.scene_file(scene), own=outputs.DEMO)
    if keys_file is not None:
        script = keys.Script(keys.read(keys_file))
    window = gui or script is None
    if window and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise BtufError("teleoperating from the keyboard needs the window, and DISPLAY is not set "
                        "(give a key script with --keys FILE to record headless)")
    from btuf_cli.plugins.registry import load_registry, warn_broken
    from btuf_cli.running.episodes import make_world, release, resolve_scene

    registry = load_registry(state["no_plugins"])
    warn_broken(registry)
    if simulator not in registry.entries["simulators"]:
        make_world(registry, simulator, False)  # raises the explained error
    name, scene_path = resolve_scene(registry, simulator, scene)
    with simulator_output_to_stderr():
        sim = make_world(registry, simulator, window)
        try:
            teleop.require(sim, simulator, keyboard=script is None)
            sim.reset(scene_path, seed)
            if window:
                say("btuf: teleoperating in the window; its text lists the keys (enter: finish)")
            took = teleop.session(sim, script, pace=window)
        finally:
            release(sim)
    samples = took["samples"]
    if not samples:
        raise BtufError(f"nothing was recorded (space starts and stops recording); no demonstration written to {path}")
    if len(samples) < demo.MIN_SAMPLES:
        raise BtufError(f"the recording holds only {len(samples)} ticks (a demonstration needs {demo.MIN_SAMPLES}); "
                        f"no demonstration written to {path}")
    how = f"--keys {keys_file}" if script is not None else "from the keyboard"
    header = {"simulator": simulator, "scene": name, "seed": seed, "bodies": took["bodies"],
              "source": f"btuf demo record {how} --seed {seed}"}
    with store.locked(path):
        store.write_atomic(path, demo.dumps({k: v for k, v in header.items() if v is not None}, samples))
    say(f"btuf: recorded {len(samples)} samples ({len(samples) * sim.tick_period:.1f} s) in {path}")
    print(path)


@command("show", on=demo_app)
def show_cmd(
    path: Path = DEMO,
    skill: Optional[Path] = typer.Option(None, "--skill", metavar="FILE", help="A learned-skill file (default: "
                                         "fit one to DEMO as `btuf teach` would, frame object)."),
    output: Path = typer.Option(..., "-o", "--output", metavar="PNG|SVG", help="The picture to write."),
):
    """Plot a demonstration against the primitive's reproduction and its generalisation to
    another pose of the body it follows: position over time, and a top view."""
    from btuf_cli.document import outputs, store
    from btuf_cli.learning import demo, skillfile

    kind = output.suffix.lower().lstrip(".")
    if kind not in ("png", "svg"):
        raise BtufError(f"-o {output}: write a .png or .svg picture")
    outputs.refuse(output, "the picture", [(path, "the demonstration shown"), (skill, "the learned skill")])
    shown = demo.read(path)
    doc = skillfile.read(skill) if skill is not None else None
    from btuf_cli.learning import plot

    data = plot.picture(plot.curves(shown, doc), kind, str(path), str(skill) if skill else None)
    with store.locked(output):
        store.write_atomic(output, data)
    say(f"btuf: wrote {output}")
