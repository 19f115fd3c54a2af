"""The `demo` commands (a sub-app on btuf's app): record a demonstration by teleoperation,
replay one to measure its facts timeline, and plot one against the movement primitive
taught from it.

``record`` and ``facts`` start the simulator and ``show`` imports numpy and matplotlib, so
each imports them inside the command.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import List, Optional

import typer

from btuf_cli.commands.base import (SCENE_OPTION, SEED_OPTION, command, command_group, given_options,
                                   simulator_output_to_stderr, state)
from btuf_cli.errors import BtufError
from btuf_cli.text import say

demo_app = command_group(
    "demo", "Demonstrations: record one by teleoperating the robot (window or key script), measure the "
            "facts along one recorded elsewhere, plot one.")

DEMO = typer.Argument(..., help="The demonstration file (JSON Lines; see the README).", metavar="DEMO")


@command("record", on=demo_app)
def record_cmd(
    ctx: typer.Context,
    path: Path = DEMO,
    scene: Optional[str] = SCENE_OPTION,
    seed: int = SEED_OPTION,
    simulator: str = typer.Option("pybullet", "--simulator", help="The simulator to teleoperate in."),
    keys_file: Optional[Path] = typer.Option(None, "--keys", metavar="FILE", help="A key script (timed key "
                                             "presses, see the README): headless, unless --gui is given too."),
    gui: bool = typer.Option(False, "--gui", help="Open the window also when a key script drives the session."),
    world: Optional[Path] = typer.Option(None, "--world", metavar="FILE", help="Start in the world a world file "
                                         "holds (its scene and seed), not in a fresh scene; the file is only read."),
    vary: Optional[List[str]] = typer.Option(None, "--vary", metavar="PATH=VALUE", help="Set a scene field, as "
                                             "`btuf run --vary` does (one value); repeatable."),
):
    """Record a demonstration: teleoperate the arm from the keyboard in the simulator's window
    (the window lists the keys), or play a key script; `enter` finishes and writes DEMO."""
    from btuf_cli.document import outputs, store
    from btuf_cli.learning import demo, keys, teleop

    script = None
    inputs = [(keys_file, "the key script"), (world, "the world file")]
    outputs.refuse(path, "the demonstration", inputs + outputs.scene_file(scene), own=outputs.DEMO)
    if world is not None and vary:
        raise BtufError("--world cannot be combined with --vary (a world file holds one world)")
    if keys_file is not None:
        script = keys.Script(keys.read(keys_file))
    window = gui or script is None
    if window and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise BtufError("teleoperating from the keyboard needs the window, and DISPLAY is not set "
                        "(give a key script with --keys FILE to record headless)")
    from btuf_cli.plugins.registry import load_registry, warn_broken
    from btuf_cli.running import world as worlds
    from btuf_cli.running.episodes import make_world, release, resolve_scene

    saved = worlds.read_existing(world) if world is not None else None
    if saved is not None:
        simulator, scene, seed = worlds.agree(saved, str(world), given_options(ctx))
    registry = load_registry(state["no_plugins"])
    warn_broken(registry)
    if simulator not in registry.entries["simulators"]:
        make_world(registry, simulator, False)  # raises the explained error
    name, scene_path = resolve_scene(registry, simulator, scene)
    if saved is not None:
        worlds.fits(saved, str(world), simulator, name, scene_path)
    overrides = None
    if vary:
        from btuf_cli.sweeps import variation

        overrides = variation.fixed(vary, registry, simulator, scene_path)
    with simulator_output_to_stderr():
        sim = make_world(registry, simulator, window)
        try:
            teleop.require(sim, simulator, keyboard=script is None)
            if saved is not None:
                worlds.require(sim, simulator)
            worlds.begin(sim, saved, scene_path, seed, world and str(world), state["no_plugins"], overrides)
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
    where = (f" --world {world}" if world is not None else "") + f" --seed {seed}"
    where += "".join(f" --vary {field}={value:g}" for field, value in (overrides or {}).items())
    header = {"simulator": simulator, "scene": name, "seed": seed, "bodies": took["bodies"],
              "conditions": took["conditions"], "world_facts": took["world_facts"], "vary": overrides,
              "source": f"btuf demo record {how}{where}"}
    with store.locked(path):
        store.write_atomic(path, demo.dumps({k: v for k, v in header.items() if v is not None}, samples))
    say(f"btuf: recorded {len(samples)} samples ({len(samples) * sim.tick_period:.1f} s) in {path}")
    print(path)


@command("facts", on=demo_app)
def facts_cmd(
    ctx: typer.Context,
    path: Path = DEMO,
    scene: Optional[str] = SCENE_OPTION,
    seed: Optional[int] = typer.Option(None, "--seed", help="The scene's seed (default: the demonstration's, else 0)."),
    world: Optional[Path] = typer.Option(None, "--world", metavar="FILE", help="Replay in the world a world "
                                         "file holds (its scene and seed), not in a fresh scene."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", metavar="OUT", help="Write the demonstration "
                                          "with its timeline here (default: over DEMO itself)."),
):
    """Replay a demonstration in the simulator (joint targets through motor control, as a
    learned skill moves) and add its facts timeline: at every sample, which conditions hold."""
    from btuf_cli.document import outputs, store
    from btuf_cli.learning import demo, replay

    out = path if output is None else output
    # DEMO itself is the default output: a demonstration over a demonstration, its own kind
    outputs.refuse(out, "the demonstration", [(world, "the world file"), *outputs.scene_file(scene)], own=outputs.DEMO)
    store.refuse_read_only(out, out, "write its facts timeline there")  # as a read-only tree is kept
    shown = demo.read(path)
    simulator = shown.header.get("simulator", "pybullet")
    if not isinstance(simulator, str):
        raise BtufError(f"{path}: header.simulator must be a simulator's name")
    from btuf_cli.plugins.registry import load_registry, warn_broken
    from btuf_cli.running import world as worlds
    from btuf_cli.running.episodes import make_world, release, resolve_scene

    saved = worlds.read_existing(world) if world is not None else None
    if saved is not None:
        _, scene, seed = worlds.agree(saved, str(world), given_options(ctx, ("scene", "seed")))
    registry = load_registry(state["no_plugins"])
    warn_broken(registry)
    if simulator not in registry.entries["simulators"]:
        make_world(registry, simulator, False)  # raises the explained error
    wanted = scene or shown.header.get("scene")
    name, scene_path = resolve_scene(registry, simulator, wanted if isinstance(wanted, str) else None)
    if seed is None:
        seed = shown.header.get("seed", 0)  # a whole number: the reader checks it
    if saved is not None:
        worlds.fits(saved, str(world), simulator, name, scene_path)
    with simulator_output_to_stderr():
        header, samples = replay.measured(registry, shown, simulator, (name, scene_path), seed, saved,
                                          world and str(world), state["no_plugins"])
    with store.locked(store.target(out)):  # a link to DEMO stays a link
        store.write_atomic(store.target(out), demo.dumps(header, samples))
    changes = sum(a["facts"] != b["facts"] for a, b in zip(samples, samples[1:]))
    say(f"btuf: replayed {len(samples)} samples in {name} (seed {seed}): {changes} changes of facts; wrote {out}")
    print(out)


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
