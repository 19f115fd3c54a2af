"""`btuf learn --plot`: the segmented demonstrations as a picture (matplotlib, imported
here only). Per demonstration, the hand's height over time with the segments as bands
named by the skill that explains each, and under it the facts timeline (smoothed, as the
segmentation saw it). Same lesson, same bytes."""

from __future__ import annotations

from btuf_cli.learning import timeline

COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
           "tab:cyan", "tab:gray")


def _rows(shown) -> list:
    from dataclasses import replace

    return timeline.rows(replace(shown.demo, samples=shown.samples))


def picture(lesson, kind: str) -> bytes:
    """The PNG or SVG's bytes."""
    from btuf_cli.pictures.charts import pyplot

    plt = pyplot()
    blocks = []
    for shown in lesson.shown:
        blocks += [0.45, 1.1, 0.22 * len(shown.demo.conditions) + 0.45]
    fig = plt.figure(figsize=(11, sum(blocks) * 1.6 + 0.4), layout="constrained")
    grid = fig.add_gridspec(len(blocks), 1, height_ratios=blocks)
    skills = sorted({seg.chosen.name for s in lesson.shown for seg in s.segments if seg.chosen})
    colour = {name: COLOURS[k % len(COLOURS)] for k, name in enumerate(skills)}
    for d, shown in enumerate(lesson.shown):
        strip = fig.add_subplot(grid[3 * d])
        motion = fig.add_subplot(grid[3 * d + 1], sharex=strip)
        facts = fig.add_subplot(grid[3 * d + 2], sharex=strip)
        samples = shown.samples
        t0 = samples[0].t
        motion.plot([s.t - t0 for s in samples], [s.position[2] for s in samples], "k-", linewidth=1.4)
        for k, seg in enumerate(shown.segments):
            a, b = samples[seg.start].t - t0, samples[seg.until].t - t0
            name = seg.chosen.name if seg.chosen else "(no skill explains it)"
            tint = colour.get(name, "tab:red")
            for ax in (motion, facts):
                ax.axvspan(a, b, color=tint, alpha=0.12, linewidth=0)
                ax.axvline(samples[seg.end].t - t0, color=tint, linewidth=1.0, linestyle="--")
            strip.broken_barh([(a, b - a)], (0, 1), color=tint, alpha=0.35)
            params = "".join(f" {key}={value:g}" for key, value in sorted(seg.params.items()))
            strip.text(a + 0.1, 2.4 - 0.8 * (k % 3), name + params, ha="left", va="center", fontsize=7, color=tint)
        strip.set_ylim(0, 2.8)
        strip.set_yticks([])
        strip.tick_params(labelbottom=False)
        strip.set_title(f"{shown.demo.where}: {len(shown.segments)} segments, each named by the skill that explains "
                        f"it (dashed: where its last fact changed)", fontsize=9)
        motion.set_ylabel("hand z (m)")
        motion.tick_params(labelbottom=False)
        motion.grid(alpha=0.3)
        rows = _rows(shown)
        for row, (name, spans) in enumerate(reversed(rows)):
            facts.broken_barh([(a, b - a) for a, b in spans], (row + 0.15, 0.7), color="tab:green")
        facts.set_yticks([row + 0.5 for row in range(len(rows))], [name for name, _ in reversed(rows)], fontsize=7)
        facts.set_ylim(0, len(rows))
        facts.set_xlabel("time (s)")
        facts.grid(axis="x", alpha=0.3)
    goal = ", ".join(lesson.conditions) if lesson.conditions else "—"
    fig.suptitle(f"btuf learn: segments explained by skills; goal checked: {goal}", fontsize=10)
    from btuf_cli.pictures.charts import image

    return image(fig, kind)
