"""`btuf demo show`: a demonstration against its movement primitive (matplotlib and numpy,
imported here only): the primitive's reproduction from the demonstration's start, and its
generalisation to another pose of the body it follows. Same inputs, same bytes.
"""

from __future__ import annotations

from btuf_cli.learning import frames, timeline
from btuf_cli.learning.primitive import Stepper, wxyz, xyzw

#: how the body is moved for the generalisation: dx, dy (m) and a turn (rad) on the table
MOVED = (0.03, -0.05, 0.3)


def _moved(reference):
    pos, orn = reference["position"], reference["orientation"]
    yaw = frames.yaw(orn) + MOVED[2]
    import math

    return {"position": [pos[0] + MOVED[0], pos[1] + MOVED[1], pos[2]],
            "orientation": [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]}


def _rollout(doc, reference, position, orientation, dt):
    """The primitive's hand positions in the world from a start pose, in a frame."""
    pos, q = frames.into(reference, position, orientation)
    stepper = Stepper(doc["primitive"], dt, list(pos) + wxyz(q))
    t, out = [], []
    for i, y in enumerate(stepper.rollout()):
        t.append(i * dt)
        out.append(frames.out_of(reference, y[:3], xyzw(y[3:]))[0])
    return t, out


def curves(demo, doc=None) -> dict:
    """What the picture shows: the demonstration, the reproduction, the generalisation (each
    times and positions), the body's poses and the skill's frame."""
    if doc is None:  # fit one as `btuf teach` does by default
        from btuf_cli.learning.teach import fit

        body = "object" if "object" in demo.bodies else next(iter(demo.bodies), None)
        doc = fit("Shown", [demo], "object" if body else "world", body or "object")
    samples = demo.samples
    t0 = samples[0].t
    dt = (samples[-1].t - t0) / (len(samples) - 1)
    reference = None
    if doc["frame"] == "object":
        reference = demo.bodies.get(doc["body"])
        if reference is None:
            from btuf_cli.errors import BtufError

            raise BtufError(f"{demo.where}: the skill follows the {doc['body']}, whose start pose the "
                            f"demonstration does not hold")
    start = (samples[0].position, samples[0].orientation)
    shown = demo.bodies.get(doc.get("body", "object")) or next(iter(demo.bodies.values()), None)
    other = _moved(shown) if shown else None
    return {
        "demo": ([s.t - t0 for s in samples], [list(s.position) for s in samples]),
        "reproduction": _rollout(doc, reference, *start, dt),
        "generalisation": _rollout(doc, None if reference is None else _moved(reference), *start, dt),
        "body": doc.get("body", "object") if doc["frame"] == "object" else None,
        "bodies": (shown, other),
        "frame": doc["frame"],
        "name": doc["name"],
        "timeline": timeline.rows(demo),  # empty for a demonstration without its facts
    }


def picture(data: dict, kind: str, demo_name: str, skill_name: str | None) -> bytes:
    """The PNG or SVG's bytes."""
    from btuf_cli.pictures.charts import pyplot

    plt = pyplot()
    styles = (("demo", "demonstration", "k", "-"), ("reproduction", "reproduction", "tab:blue", "--"),
              ("generalisation", "generalisation (body moved)", "tab:orange", "-"))
    facts = data.get("timeline", [])
    rows = 3 + bool(facts)
    heights = (1, 1, 1) + ((0.22 * len(facts) + 0.3,) if facts else ())
    fig = plt.figure(figsize=(10, 6 + 0.3 * len(facts)), layout="constrained")
    grid = fig.add_gridspec(rows, 2, width_ratios=(1.2, 1), height_ratios=heights)
    axes = [fig.add_subplot(grid[i, 0]) for i in range(3)]
    top = fig.add_subplot(grid[:3, 1])
    if facts:
        _draw_timeline(fig.add_subplot(grid[3, :], sharex=axes[0]), facts)
    for key, label, color, line in styles:
        t, xyz = data[key]
        for i, ax in enumerate(axes):
            ax.plot(t, [p[i] for p in xyz], line, color=color, label=label, linewidth=1.6)
        top.plot([p[1] for p in xyz], [p[0] for p in xyz], line, color=color, label=label, linewidth=1.6)
        top.plot([xyz[-1][1]], [xyz[-1][0]], "o", color=color, markersize=5)
    for i, ax in enumerate(axes):
        ax.set_ylabel(f"{'xyz'[i]} (m)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("" if facts else "time (s)")
    axes[0].legend(fontsize=8, loc="best")
    shown, other = data["bodies"]
    for pose, color, label in ((shown, "k", "body as shown"), (other, "tab:orange", "body moved")):
        if pose is not None and data["body"] is not None:
            top.plot([pose["position"][1]], [pose["position"][0]], "s", color=color, markersize=11,
                     fillstyle="none", label=label)
    top.set_xlabel("y (m)")
    top.set_ylabel("x (m, away from the robot)")
    top.set_title("top view", fontsize=10)
    top.invert_xaxis()  # +y to the left, as the robot sees it
    top.set_aspect("equal", adjustable="datalim")
    top.grid(alpha=0.3)
    top.legend(fontsize=8, loc="best")
    follows = f"frame object ({data['body']})" if data["frame"] == "object" else "frame world"
    source = f"skill {data['name']} ({skill_name})" if skill_name else "a primitive fitted to it"
    fig.suptitle(f"{demo_name} against {source}, {follows}", fontsize=10)
    from btuf_cli.pictures.charts import image

    return image(fig, kind)


def _draw_timeline(ax, facts) -> None:
    """The facts timeline under the motion: one row per condition, filled where it holds."""
    for row, (name, spans) in enumerate(reversed(facts)):
        ax.broken_barh([(a, b - a) for a, b in spans], (row + 0.15, 0.7), color="tab:green")
    ax.set_yticks([row + 0.5 for row in range(len(facts))], [name for name, _ in reversed(facts)], fontsize=8)
    ax.set_ylim(0, len(facts))
    ax.set_xlabel("time (s)")
    ax.set_title("facts (filled where the condition holds)", fontsize=9)
    ax.grid(axis="x", alpha=0.3)
