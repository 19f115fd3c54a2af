"""The `sweep` command: how robust is each tree? Every tree runs over the same episodes
(same seeds, same variations, same disturbances), the results go into a results file
as they finish, and a report with confidence intervals and a picture comes out.

Only cheap modules at module level: the simulator, py_trees and matplotlib are
imported inside the command.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional

import typer

from btuf_cli.commands.base import command, state, trees_given
from btuf_cli.errors import BtufError
from btuf_cli.text import say

EXECUTORS = ("local", "ray")

# The options of the commands that run a tree over planned episodes (sweep, repair).
SCENE = typer.Option(None, "--scene", help="A registered scene or a scene file.")
SIMULATOR = typer.Option("pybullet", "--simulator", help="The simulator.")
VARY = typer.Option(None, "--vary", help="PATH=VALUE or PATH=LOW..HIGH (drawn per episode from its seed); repeatable.")
DISTURB = typer.Option(
    None, "--disturb", help="A disturbance during every episode, e.g. obstacle.appear@ReachObjectWithArm.")
EXECUTOR = typer.Option("local", "--executor", help="local (this machine) or ray (a Ray cluster).")
ADDRESS = typer.Option(
    None, "--address", help="With --executor ray: the cluster (default: $RAY_ADDRESS, else a new local one).")
MAX_TICKS = typer.Option(None, "--max-ticks", help="Stop (and fail) an episode after N ticks.")
TIMEOUT = typer.Option(600.0, "--timeout", help="Stop (and fail) an episode after this many SIMULATED seconds.")


@command("sweep")
def sweep_cmd(
    trees: List[Path] = typer.Argument(..., help="The tree files to compare; none is changed.", metavar="TREE...",
                                       callback=trees_given),
    scene: Optional[str] = SCENE,
    simulator: str = SIMULATOR,
    episodes: int = typer.Option(..., "--episodes", help="Episodes per tree (and per grid cell): seeds SEED…SEED+N-1."),
    seed: int = typer.Option(0, "--seed", help="The first episode's seed."),
    vary: Optional[List[str]] = VARY,
    grid: Optional[List[str]] = typer.Option(None, "--grid", help="PATH=V1,V2,…: every value, a grid axis (at most two)."),
    disturb: Optional[List[str]] = DISTURB,
    output: Path = typer.Option(..., "--output", "-o", help="The report (JSON)."),
    results: Optional[Path] = typer.Option(
        None, "--results", help="The results file (JSON Lines; default: REPORT's name with .results.jsonl)."),
    picture: Optional[Path] = typer.Option(None, "--picture", help="The picture (PNG; default: REPORT's name with .png)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the sweep its results file holds."),
    jobs: int = typer.Option(1, "--jobs", "-j", help="Worker processes (or Ray tasks at once); same results as --jobs 1."),
    executor: str = EXECUTOR,
    address: Optional[str] = ADDRESS,
    max_ticks: Optional[int] = MAX_TICKS,
    timeout: float = TIMEOUT,
    as_json: bool = typer.Option(False, "--json", help="Print the report on stdout too."),
):
    """Run every TREE over the same varied episodes; write the report (success rate with
    95% interval per tree and grid cell, most common failure, means) and its picture."""
    import gc

    gc.enable()
    from btuf_cli.commands.base import simulator_output_to_stderr
    from btuf_cli.commands.run import _capped_jobs
    from btuf_cli.document import store
    from btuf_cli.running.episodes import Spec
    from btuf_cli.sweeps import executor as executors
    from btuf_cli.sweeps import report as reports
    from btuf_cli.sweeps import results as stored

    check_options(episodes, jobs, executor, address, max_ticks, timeout)
    results = results or output.with_name(output.stem + ".results.jsonl")
    picture = picture or output.with_name(output.stem + ".png")
    if len({Path(p).resolve() for p in (output, results, picture)}) < 3:
        raise BtufError("the report, the results file and the picture must be three different files")
    _refuse_outputs(trees, scene, output, results, picture)
    texts, names = [], []
    for tree in trees:
        texts.append(store.read_text(tree))
        store.loads(texts[-1], str(tree))
        names.append(str(tree))
    if len(set(names)) < len(names):
        raise BtufError("a tree is given twice")

    registry, scene_name, scene_path, variation = episodes_world(simulator, scene, vary, grid, disturb)
    from btuf_cli.running import compile as compiler
    from btuf_cli.document.cache import fingerprint

    for text, name in zip(texts, names):
        compiler.plan(store.loads(text, name), registry, simulator)  # unknown leaves: exit 2 now

    specs = [Spec(tree_text=text, tree_where=name, simulator=simulator, scene=scene_path, max_ticks=max_ticks,
                  timeout=timeout, no_plugins=state["no_plugins"]) for text, name in zip(texts, names)]
    cells = variation.cells() or [{}]
    meta = {"simulator": simulator, "scene": scene_name, "seed": seed, "episodes": episodes,
            "variation": variation.as_dict(), "max_ticks": max_ticks, "timeout": timeout}
    header = {"btuf_sweep": stored.FORMAT, **meta,
              "trees": [{"tree": n, "fingerprint": fingerprint(t)} for n, t in zip(names, texts)],
              **stored.provenance(scene_path, registry)}
    header = json.loads(json.dumps(header))  # as the file will hold it (tuples become lists)
    def overrides(cell: int, episode: int) -> dict | None:
        return variation.overrides(seed + episode, cells[cell])

    def drawn(cell: int, episode: int) -> dict:
        """The values a results line records: the overrides less the disturbances."""
        return {k: v for k, v in (overrides(cell, episode) or {}).items() if k != "disturb"}

    expect = stored.Plan(len(trees), len(cells), episodes, seed, drawn, max_ticks)
    planned = expect.planned
    totals = reports.Report(names, cells, meta["variation"])

    with store.locked(store.target(results)):  # one sweep at a time writes a results file
        found, any_episode, keep = stored.header(results)
        if found is not None and not any_episode:  # a sweep killed before its first episode: nothing to keep
            try:
                results.unlink()
            except OSError as exc:
                raise store.os_error(results, exc, "remove the results file") from None
            say(f"btuf: note: {results} held no finished episode; starting it afresh")
            found, keep = None, 0
        if found is not None and not resume:
            raise BtufError(f"{results}: holds an earlier sweep; add --resume to continue it, or remove it")
        if found is not None and found != header:
            raise BtufError(f"{results}: holds a different sweep ({stored.differences(found, header)}); "
                            "give another --results or remove it")
        finished = stored.Finished()
        if found is not None:  # every line checked, into the report's totals one at a time
            finished, keep = stored.scan(results, expect, totals.add)
        count = planned - len(finished)
        running: dict[int, tuple[int, int, int]] = {}  # task number: (tree, cell, episode), until it ends

        def tasks():
            for n, place in enumerate(finished.missing(planned)):
                (c, e), t = divmod(place // expect.trees, episodes), place % expect.trees
                running[n] = t, c, e
                yield t, seed + e, e, overrides(c, e)

        if resume and len(finished):
            say(f"btuf: resuming: {len(finished)} of {planned} episodes done, {count} to run")
        appender = stored.Appender(results, header, keep)
        console = None
        if sys.stderr.isatty():
            from rich.console import Console

            console = Console(stderr=True, highlight=False)
        from btuf_cli.commands.run import _progress

        progress = _progress(console, count)

        def on_done(data: dict, n: int) -> None:
            t, c, e = running.pop(n)
            if data.get("stopped") == "interrupted" or data.get("skipped"):
                return  # stopped halfway: run again on --resume
            record = {"tree": t, "cell": c, "episode": e, "seed": data["seed"], "vary": drawn(c, e),
                      **{k: data.get(k) for k in ("result", "ticks", "sim_time", "failed_node", "reason",
                                                  "goal_met", "world")}}
            record = stored.written(record, expect)
            appender.add(record)
            totals.add(record)
            progress.done_one(data)

        # a cluster of this machine's cores gets no more workers than --jobs would; a cluster
        # of others' runs at most --jobs episodes at once, on whatever nodes it has
        address = executors.ray_address(address) if executor == "ray" else None
        here = executor == "local" or address == "local"
        workers = _capped_jobs(jobs, max(count, 1)) if here else jobs
        try:
            with simulator_output_to_stderr(), progress:
                interrupted = executors.run(specs, tasks(), count, workers, on_done, executor, address)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            appender.close()
    report = totals.build(planned, meta)
    report["results"], report["picture"] = str(results), str(picture)
    for line in reports.lines(report):
        print(line, file=sys.stderr)
    if interrupted:
        # the file's word: Ctrl-C may land between a line's write and any count kept here
        kept = len(stored.scan(results, expect, lambda record: None)[0])
        if kept:
            say(f"btuf: interrupted: {kept} of {planned} episodes are in {results}; "
                "run the same command with --resume to finish")
        else:
            say("btuf: interrupted before an episode finished; nothing was written")
        raise typer.Exit(130)
    from btuf_cli.sweeps.plot import picture as draw

    text = json.dumps(report, ensure_ascii=False, indent=2, sort_keys=True) + "\n"
    store.write_atomic(output, text)
    store.write_atomic(picture, draw(report, totals))
    say(f"btuf: wrote {output} and {picture}")
    if as_json:
        print(text, end="")


def check_options(episodes: int, jobs: int, executor: str, address: str | None, max_ticks: int | None,
                  timeout: float) -> None:
    """Exit 2, before any work, for the counts and executor options a sweep refuses
    (``sweep`` and ``repair`` take the same)."""
    from btuf_cli.running.tally import checked_count
    from btuf_cli.sweeps import executor as executors

    if episodes < 1:
        raise BtufError("--episodes must be at least 1")
    checked_count(episodes, "--episodes")
    if jobs < 1:
        raise BtufError("--jobs must be at least 1")
    if executor not in EXECUTORS:
        raise BtufError(f"--executor must be one of {', '.join(EXECUTORS)}")
    if address is not None and executor != "ray":
        raise BtufError("--address is for --executor ray")
    if max_ticks is not None and max_ticks < 1:
        raise BtufError("--max-ticks must be at least 1")
    if not 0 < timeout < float("inf"):
        raise BtufError("--timeout must be a positive, finite number of simulated seconds")
    if executor == "ray":
        executors.ray_module()  # exit 2 with the install command, before any work


def episodes_world(simulator: str, scene: str | None, vary, grid, disturb):
    """The registry, the scene (name, path) and the variation of a sweep's episodes;
    exit 2 for a simulator, scene or variation that cannot be, before any world starts."""
    from btuf_cli.plugins.registry import load_registry, warn_broken
    from btuf_cli.running.episodes import make_world, resolve_scene
    from btuf_cli.sweeps import variation as variations

    registry = load_registry(state["no_plugins"])
    warn_broken(registry)
    if simulator not in registry.entries["simulators"]:
        make_world(registry, simulator, False)  # raises the explained error
    scene_name, scene_path = resolve_scene(registry, simulator, scene)
    variables, _ = variations.simulator_offers(registry, simulator)
    variation = variations.parse(vary, grid, disturb, variables, simulator)
    variations.check(variation, registry, simulator, scene_path)
    return registry, scene_name, scene_path, variation


def _refuse_outputs(trees, scene, output, results, picture) -> None:
    """The report, the results file and the picture may replace no tree, no scene file and
    no file of btuf's; the results file, which a sweep appends to, only a results file
    (whose header then decides: another sweep's is refused below, this one's resumed)."""
    from btuf_cli.document import outputs

    inputs = [(tree, "the tree") for tree in trees] + outputs.scene_file(scene)
    outputs.refuse(output, "the report", inputs)
    outputs.refuse(picture, "the picture", inputs)
    outputs.refuse(results, "the results", inputs, own=outputs.RESULTS, only_own=True)
