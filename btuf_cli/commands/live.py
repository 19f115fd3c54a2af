"""The live terminal view of a run (stderr, only on a terminal).

Each node is coloured by its status as in the handout's Figure 1 — green SUCCESS, red
FAILURE, blue RUNNING, dim when never ticked — and marked with a symbol too, so that
the view reads the same without colours (``NO_COLOR=1``): ✓ success, ✗ failure,
▶ running, ◌ halted (it was running, then stopped: pre-empted or at a limit), · never
ticked. The view is redrawn at most ``fps`` times a wall-clock second, so a fast run
pays almost nothing for it.
"""

from __future__ import annotations

import time

from btuf_cli.commands.view import label
from btuf_cli.text import markup

#: status → (style, symbol); HALTED: ticked, then stopped (INVALID after RUNNING); UNTICKED: never ticked.
STYLE = {"SUCCESS": ("green", "✓"), "FAILURE": ("red", "✗"), "RUNNING": ("blue", "▶"),
         "HALTED": ("dim italic", "◌"), "UNTICKED": ("dim", "·")}
MAX_LINES = 120


class LiveView:
    """``with LiveView(console) as view: view.attach(compiled); … view.tick(n)``."""

    def __init__(self, console, fps: float = 12.0, title: str = ""):
        self.console = console
        self.period = 1.0 / fps
        self.title = title
        self.compiled = None
        self.live = None
        self.next_draw = 0.0
        self.ticks = 0
        self.tracker = None

    def __enter__(self):
        from rich.live import Live

        self.live = Live(console=self.console, auto_refresh=False, transient=False, redirect_stdout=False,
                         redirect_stderr=False)
        self.live.__enter__()
        return self

    def __exit__(self, *exc):
        if self.live is not None:
            self.live.__exit__(*exc)
        return False

    def attach(self, compiled, tracker=None) -> None:
        """Show ``compiled``; with a tracker, each node's last recorded status (what Figure 1 shows:
        finished actions stay green after their sequence moved on)."""
        self.compiled = compiled
        self.tracker = tracker
        self.next_draw = 0.0

    def tick(self, tick: int, final: bool = False) -> None:
        self.ticks = tick
        now = time.monotonic()
        if final or now >= self.next_draw:
            self.next_draw = now + self.period
            self.draw()

    def draw(self) -> None:
        if self.live is None or self.compiled is None:
            return
        statuses = self.tracker.last if self.tracker is not None else None
        self.live.update(render(self.compiled, self.title, self.ticks, statuses), refresh=True)


def render(compiled, title: str = "", ticks: int = 0, statuses=None):
    """A rich renderable of the tree with each node's status: ``statuses`` (behaviour → Status,
    e.g. a Tracker's last recorded ones) or else the behaviours' current status."""
    from rich.tree import Tree as RichTree

    tree = compiled.tree
    behaviours = compiled.behaviour_of

    def status_of(behaviour) -> str:
        if behaviour is None:
            return "UNTICKED"
        if statuses is not None:
            found = statuses.get(behaviour)
            if found is None:
                return "UNTICKED"
            return "HALTED" if found.value == "INVALID" else found.value
        value = behaviour.status.value  # without a tracker a halted node cannot be told apart
        return "UNTICKED" if value == "INVALID" else value

    show = None
    if len(tree.nodes) > MAX_LINES:
        # Big trees: only what has been ticked, with its ancestors.
        parents = tree.parents()
        show = set()
        for node_id, behaviour in behaviours.items():
            if status_of(behaviour) != "UNTICKED":
                while node_id is not None and node_id not in show:
                    show.add(node_id)
                    node_id = parents.get(node_id)
        show.add(tree.root)

    def text(node_id: str) -> str:
        node = tree.nodes[node_id]
        behaviour = behaviours.get(node_id)
        status = status_of(behaviour)
        style, symbol = STYLE[status]
        body = f"[{style}]{symbol} {markup(label(node))}[/] [dim]\\[{markup(node.id)}][/]"
        message = getattr(behaviour, "feedback_message", "") if status in ("RUNNING", "FAILURE") else ""
        if message and node.is_leaf:
            body += f" [dim]{markup(str(message)[:80])}[/]"
        return body

    top = RichTree(f"[bold]{markup(title or tree.name)}[/] [dim]tick {ticks}[/]")
    lines = 0
    hidden = 0
    stack = [(top, tree.root)]
    while stack:
        branch, node_id = stack.pop()
        if show is not None and node_id not in show:
            hidden += 1
            continue
        if lines >= MAX_LINES:
            hidden += 1
            continue
        lines += 1
        child_branch = branch.add(text(node_id))
        for child in reversed(tree.nodes[node_id].children):
            stack.append((child_branch, child))
    if hidden:
        top.add(f"[dim]… {hidden} more nodes not shown[/]")
    return top


class EpisodeProgress:
    """A progress bar for --episodes (stderr, terminal only)."""

    def __init__(self, console, total: int):
        self.console, self.total = console, total
        self.progress = None
        self.task = None
        self.successes = 0
        self.done = 0

    def __enter__(self):
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.progress = Progress(
            TextColumn("episodes"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[rate]}"),
            TimeElapsedColumn(), console=self.console, transient=False,
        )
        self.progress.__enter__()
        self.task = self.progress.add_task("episodes", total=self.total, rate="")
        return self

    def __exit__(self, *exc):
        if self.progress is not None:
            self.progress.__exit__(*exc)
        return False

    def done_one(self, data: dict) -> None:
        self.done += 1
        self.successes += data.get("result") == "SUCCESS"
        rate = f"{self.successes}/{self.done} succeeded"
        self.progress.update(self.task, advance=1, rate=rate)

    # the episode loop calls these for the tree view; a progress bar ignores them
    def attach(self, compiled, tracker=None) -> None:
        pass

    tick = None  # no tree view while a progress bar shows
