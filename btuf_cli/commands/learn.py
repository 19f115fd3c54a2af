"""The `learn` command: a behaviour tree from demonstrations of the task, or (``--adapt``)
the edit that adds to a tree what a new demonstration shows it lacks. The reasoning is
btuf_cli/treelearning's; this module reads, checks and writes."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from btuf_cli.commands.base import (
    SCENE_OPTION, RenderOpt, TreeArg, command, create, edit, maybe_render, print_json, state, tell,
)
from btuf_cli.errors import BtufError
from btuf_cli.text import say


def _registry():
    from btuf_cli.plugins.registry import load_registry, warn_broken

    registry = load_registry(state["no_plugins"])
    warn_broken(registry)
    return registry


def _check_goal(registry, goal: list[str], demos: list) -> list[str]:
    from btuf_cli.document.model import split_name

    checked = []
    for text in goal:
        _plugin, name = split_name(text.rstrip("?"), "condition")
        registry.find("conditions", name)  # an unknown condition: exit 2 with the close names
        if not any(name in d.conditions for d in demos):
            raise BtufError(f"--goal {text}: the demonstrations do not measure {name} (their timelines: "
                            f"{', '.join(demos[0].conditions) or 'none'})")
        checked.append(name)
    return checked


def _unexplained(lesson) -> BtufError:
    shown, seg = lesson.unexplained[0]
    t0 = shown.samples[0].t
    changed = sorted(seg.made_true) + [f"!{f}" for f in sorted(seg.made_false)]
    near = [f"{name} {why}" for name, why in seg.refused if not why.startswith("does not achieve")]
    closest = "; ".join(near[:3]) or f"no installed skill achieves {', '.join(sorted(seg.made_true)) or 'that'}"
    return BtufError(f"{shown.demo.where}: no skill explains the segment {shown.samples[seg.start].t - t0:.2f}–"
                     f"{shown.samples[seg.end].t - t0:.2f} s ({', '.join(changed)}): {closest}; teach a skill from "
                     f"it with --teach-missing")


def _write_taught(taught, demos, force: bool) -> None:
    from btuf_cli.document import outputs, store

    for path, text, name in taught:
        outputs.refuse(path, "the learned skill", [(d, "a demonstration") for d in demos], own=outputs.SKILL,
                       owns=lambda p, name=name: outputs.skill_name(p) == name)
        if path.exists() and path.read_bytes() != text.encode() and not force:
            raise BtufError(f"{path} exists with other contents (use --force to write over it)")
    for path, text, name in taught:
        path.parent.mkdir(parents=True, exist_ok=True)
        with store.locked(path):
            store.write_atomic(path, text)
        say(f"btuf: taught {name} from its segment: {path}")


@command("learn")
def learn_cmd(
    ctx: typer.Context,
    tree: Path = TreeArg,
    demos: List[Path] = typer.Argument(..., help="Demonstrations of the task (JSON Lines with a facts timeline).",
                                       metavar="DEMO…"),
    scene: Optional[str] = SCENE_OPTION,
    world: Optional[Path] = typer.Option(None, "--world", metavar="FILE", help="Measure the facts of a "
                                         "demonstration without a timeline in the world a world file holds."),
    goal: Optional[List[str]] = typer.Option(None, "--goal", help="A condition the task achieves (repeatable; "
                                             "default: what every demonstration made hold)."),
    teach_missing: bool = typer.Option(False, "--teach-missing", help="Teach a skill from each segment no "
                                       "skill explains (into skills/ beside TREE)."),
    adapt: bool = typer.Option(False, "--adapt", help="Add to the existing TREE what the demonstrations show "
                               "that it lacks (one edit)."),
    explain: bool = typer.Option(False, "--explain", help="Print the segmentation: each segment, the skill "
                                 "chosen, why, and the alternatives."),
    as_json: bool = typer.Option(False, "--json", help="The segmentation and the plan as JSON on stdout."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing tree (and taught skills)."),
    name: Optional[str] = typer.Option(None, "--name", help="The new tree's name (default: the file's stem)."),
    plot: Optional[Path] = typer.Option(None, "--plot", metavar="PNG|SVG", help="Draw the segmented "
                                        "demonstrations: the segments and their skills over the facts timeline."),
    render: Optional[Path] = RenderOpt,
):
    """Learn a tree from demonstrations: cut each where its facts change, explain every
    segment by a skill, and build the guided tree (or, with --adapt, add what TREE lacks)."""
    from btuf_cli.analysis.factflow import start_facts
    from btuf_cli.document import model, store
    from btuf_cli.learning import demo as demofile
    from btuf_cli.treelearning import build, lesson as lessons, missing, plan

    if adapt and (name is not None or force):
        raise BtufError("--adapt edits TREE as it is: leave out --name and --force")
    if adapt and as_json:
        raise BtufError("--adapt prints the new ids, as an edit does: leave out --json (--explain shows the segments)")
    name = name or tree.stem
    model.check_text(name, "--name")
    inputs = [(path, "a demonstration") for path in demos] + ([(world, "the world file")] if world else [])
    if plot is not None:
        _check_plot(plot, tree, inputs)
    read = [demofile.read(path) for path in demos]
    registry = _registry()
    simulator, scene_name = lessons.origin(read, scene)
    if simulator not in registry.entries["simulators"]:
        raise BtufError(f"the demonstrations come from the simulator {simulator!r}, which is not installed")
    read = _with_timelines(read, registry, simulator, scene_name, world)
    wanted = _check_goal(registry, goal or [], read)
    declared, _closed = start_facts(registry, simulator, scene_name)
    lesson = lessons.study(read, registry, simulator, scene_name, declared)
    if lesson.unexplained and not teach_missing:
        raise _unexplained(lesson)
    if lesson.unexplained:
        folder = tree.parent / "skills"  # beside the tree, where btuf looks first
        taught = missing.teach(lesson, registry, folder)
        _write_taught(taught, demos, force)
        registry = _registry()  # the taught skills are installed now: learn again with them
        lesson = lessons.study(read, registry, simulator, scene_name, declared)
        taught_names = {n: str(p) for p, _t, n in taught}
        for shown in lesson.shown:
            for seg in shown.segments:
                if seg.chosen is not None and seg.chosen.name in taught_names:
                    seg.taught = taught_names[seg.chosen.name]
        if lesson.unexplained:
            raise BtufError("a taught skill does not explain the segment it was taught from", 3)
    if adapt:
        steps = [plan.step_of(seg) for shown in lesson.shown for seg in shown.segments]
        _show(lesson, explain, False, tree)
        lacking = build.lacking(store.load(tree), steps)
        if not lacking:
            tell(f"{tree}: unchanged (it has every action the demonstrations show)")
            return
        edit(ctx, tree, lambda t: build.adapt(t, registry, build.lacking(t, steps)), render, tuple(inputs))
        _plot(lesson, plot)
        return
    lessons.conclude(lesson, wanted)
    _show(lesson, explain, False, tree)
    learned = build.new_tree(name, registry, lesson)
    create(ctx, tree, store.dumps(learned), force, inputs=tuple(inputs),
           learned_from=[{"file": d.where, "sha256": d.sha256} for d in read])
    _show(lesson, False, as_json, tree)  # once the tree is written: a script reads what happened
    tell(f"{tree}: learned {name!r} from {len(read)} demonstration(s): {len(learned.nodes)} nodes")
    maybe_render(learned, render)
    _plot(lesson, plot)


def _check_plot(plot: Path, tree: Path, inputs: list) -> None:
    from btuf_cli.document import outputs

    if plot.suffix.lower() not in (".png", ".svg"):
        raise BtufError(f"--plot {plot}: write a .png or .svg picture")
    outputs.refuse(plot, "the picture", [(tree, "the tree"), *inputs])


def _plot(lesson, plot: Optional[Path]) -> None:
    if plot is None:
        return
    from btuf_cli.document import store
    from btuf_cli.treelearning import picture

    data = picture.picture(lesson, plot.suffix.lower().lstrip("."))
    with store.locked(plot):
        store.write_atomic(plot, data)
    say(f"btuf: wrote {plot}")


def _with_timelines(read: list, registry, simulator: str, scene: Optional[str], world: Optional[Path]) -> list:
    """The demonstrations, each one without a facts timeline replayed in the simulator to
    measure it (as `btuf demo facts` does; from the hand's poses by inverse kinematics
    where it has no joint positions), in the world file's world where one is given."""
    if all(shown.conditions for shown in read):
        return read
    import dataclasses

    from btuf_cli.commands.base import simulator_output_to_stderr
    from btuf_cli.learning import demo as demofile, replay
    from btuf_cli.running import world as worlds
    from btuf_cli.running.episodes import resolve_scene

    saved = worlds.read_existing(world) if world is not None else None
    if saved is not None and scene is None:
        scene = saved.get("scene")
    name, scene_path = resolve_scene(registry, simulator, scene)
    if saved is not None:
        worlds.fits(saved, str(world), simulator, name, scene_path)
    out = []
    for shown in read:
        if not shown.conditions:
            # a whole number: the reader checks it
            seed = saved["seed"] if saved is not None else shown.header.get("seed", 0)
            say(f"btuf: {shown.where} has no facts timeline: replaying it in {name} (seed {seed}) to measure it")
            with simulator_output_to_stderr():
                header, samples = replay.measured(registry, shown, simulator, (name, scene_path), seed, saved,
                                                  world and str(world), state["no_plugins"])
            measured = demofile.parse(demofile.dumps(header, samples).encode(), shown.where)
            shown = dataclasses.replace(measured, sha256=shown.sha256)  # the history names the file as given
        out.append(shown)
    return out


def _show(lesson, explain: bool, as_json: bool, tree: Path) -> None:
    from btuf_cli.treelearning import report

    if explain:
        for line in report.table(lesson):
            say(line)
    if as_json:
        print_json({"tree": str(tree), **report.as_json(lesson)}, ensure_ascii=False)
