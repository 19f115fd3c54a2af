"""`btuf session TREE`: the thesis's loop at a prompt — edit, run, watch it fail, adapt, run again.

Each line is a btuf command without the ``btuf TREE`` prefix (``add-action
ReachObjectWithArm``, ``chain --at 1 …``, ``run``, ``undo``, ``world show``) and runs
through the same code as the one-shot command, so every edit goes through the tree
file, its history and its lock: a session and one-shot commands in another shell can be
mixed. Runs continue one world (``--world FILE``, or a temporary one for the session)
in one simulator that stays alive, window included, between runs.

A failed line does not end the session. Piped in, the session exits with the highest
exit status of its lines (0 when every line succeeded), so that a script can tell, and
Ctrl-C ends it (130); at the prompt each failure is shown as it happens, Ctrl-C only
abandons the line or the command, and `quit` exits 0.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Optional

import typer

from btuf_cli.commands.base import command, error, run, state, trees_given
from btuf_cli.errors import BtufError

#: commands that take the tree as their first argument (the session inserts it)
TREE_COMMANDS = ("add-action", "add-condition", "add-node", "chain", "remove", "attach", "show", "undo", "log",
                 "stats", "run", "check", "render", "export", "repair")
#: commands that change the tree (a --render picture is redrawn after each)
EDITS = ("add-action", "add-condition", "add-node", "chain", "remove", "attach", "undo", "repair")
WORLD_COMMANDS = ("show", "set", "snapshot")
QUIT = ("quit", "exit")
#: The longest line a session reads: far more than any command needs, and splitting a line
#: into words (shlex) takes time that grows with the square of a word's length.
MAX_LINE = 64 * 1024
HELP = """commands (as on the command line, without `btuf TREE`):
  add-action SKILL …  add-condition C …  add-node KIND …  chain …  remove ID  attach OTHER …  undo
  show  log  stats  check  render -o FILE  export -o FILE.xml
  run [--max-ticks N] [--json] …      continues the session's world
  repair [--ask] [--episodes N] …     tries btuf's proposed edits over new worlds of the session's scene
  world show [--json]  world set SETTING…  world snapshot -o PNG
  help  quit (or Ctrl-D)"""


def argv_for(line: str, tree: str, world: str, new_world: bool, start: list[str]) -> Optional[list[str]]:
    """The one-shot command line a session line stands for (None for an empty line)."""
    import shlex

    if len(line) > MAX_LINE:
        raise BtufError(f"the line is longer than {MAX_LINE} characters (btuf's limit for a session line)")
    try:
        words = shlex.split(line)
    except ValueError as exc:
        raise BtufError(f"cannot read the line: {exc}") from None
    if not words:
        return None
    name, rest = words[0], words[1:]
    if name == "world":
        if not rest or rest[0] not in WORLD_COMMANDS:
            raise BtufError(f"world: say one of {', '.join(WORLD_COMMANDS)}")
        return ["world", rest[0], world, *rest[1:]]
    if name not in TREE_COMMANDS:
        raise BtufError(f"unknown command {name!r} in a session (`help` lists them)")
    if name == "run":
        return ["run", tree, "--world", world, *(start if new_world else []), *rest]
    if name == "repair":  # its episodes are new worlds of the session's simulator and scene
        return ["repair", tree, *(w for w in start if w != "--gui"), *rest]
    return [name, tree, *rest]


def _prefix() -> list[str]:
    return (["--no-plugins"] if state["no_plugins"] else []) + (["--debug"] if state["debug"] else [])


def _readline(words: list[str]):
    """Line editing, history and Tab completion (commands, skill and condition names), when
    the terminal has readline."""
    try:
        import readline
    except ImportError:
        return
    vocabulary = sorted(set(words))

    def complete(text, state):
        matches = [w + " " for w in vocabulary if w.startswith(text)]  # a word done: go on typing
        return matches[state] if state < len(matches) else None

    readline.set_completer(complete)
    readline.set_completer_delims(" \t")
    readline.parse_and_bind("tab: complete")


@command("session")
def session_cmd(
    tree: Path = typer.Argument(..., help="The tree file (TOML); it is edited through its history and lock.",
                                metavar="TREE", callback=trees_given),
    scene: Optional[str] = typer.Option(None, "--scene", help="The scene of the session's world (a new world)."),
    simulator: str = typer.Option("pybullet", "--simulator", help="The simulator of a new world."),
    seed: int = typer.Option(0, "--seed", help="Seed of a new world's randomization."),
    gui: bool = typer.Option(False, "--gui", help="Open the simulator's window; it stays open between runs."),
    world: Optional[Path] = typer.Option(
        None, "--world", help="Continue this world file (default: a new world that lasts as long as the session)."
    ),
    render: Optional[Path] = typer.Option(None, "--render", help="Redraw the tree into FILE after every edit."),
):
    """An interactive session on one tree: btuf's commands at a prompt, one simulator kept alive."""
    import tempfile

    from btuf_cli.running import episodes

    folder = None
    if world is None:
        folder = tempfile.mkdtemp(prefix="btuf-session-")
        world = Path(folder) / "world.json"
    start = ["--simulator", simulator, "--seed", str(seed)] + (["--scene", scene] if scene else [])
    if gui:
        start.append("--gui")
    interactive = sys.stdin.isatty()
    if interactive:
        from btuf_cli.plugins.registry import load_registry

        registry = load_registry(state["no_plugins"])
        _readline([*TREE_COMMANDS, "world", *WORLD_COMMANDS, "help", *QUIT, *registry.names("skills"),
                   *registry.names("conditions")])
    episodes.kept_worlds = {}
    prefix = _prefix()
    worst = 0
    try:
        while True:
            try:
                line = input("btuf> " if interactive else "")
            except EOFError:
                break
            except KeyboardInterrupt:
                if not interactive:
                    raise
                print(file=sys.stderr)  # a fresh line, as in a shell
                continue
            if line.strip() in QUIT:
                break
            if line.strip() == "help":
                print(HELP, file=sys.stderr)
                continue
            try:
                argv = argv_for(line, str(tree), str(world), not world.exists(), start)
            except BtufError as exc:
                error(str(exc))
                worst = max(worst, exc.code)
                continue
            if argv is None:
                continue
            code = run(prefix + argv) or 0
            sys.stdout.flush()
            if code == 130:  # Ctrl-C during the command (which said so)
                if not interactive:
                    raise typer.Exit(130)
                continue
            worst = max(worst, code)
            if render is not None and argv[0] in EDITS and code == 0:
                run(prefix + ["render", str(tree), "-o", str(render)])
            if interactive and code not in (0, None):
                print(f"btuf: exit {code}", file=sys.stderr)
    finally:
        for sim in (episodes.kept_worlds or {}).values():
            try:
                sim.close()
            except Exception:  # noqa: BLE001 - closing at the end is best effort
                pass
        episodes.kept_worlds = None
        if folder is not None:
            for name in os.listdir(folder):
                os.unlink(os.path.join(folder, name))
            os.rmdir(folder)
    if worst and not interactive:
        raise typer.Exit(worst)
