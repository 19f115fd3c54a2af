"""The sweep's picture (matplotlib, imported here only): success rate against the varied
parameter, one line per tree, with 95% intervals; a heat map per tree for two grid axes;
bars per tree when nothing varies along an axis."""

from __future__ import annotations

import io


def picture(report: dict, totals) -> bytes:
    """The PNG's bytes (the same bytes for the same report); ``totals``: the ``report.Report``
    that built it, for the points along the varied parameter."""
    from btuf_cli.pictures.charts import pyplot

    plt = pyplot()
    trees = report["trees"]
    grid = report["variation"]["grid"]
    if len(grid) == 2:
        (px, xs), (py, ys) = grid.items()
        fig, axes = plt.subplots(1, len(trees), figsize=(4.2 * len(trees) + 1, 4.0), squeeze=False,
                                 layout="constrained")
        for i, tree in enumerate(trees):
            ax = axes[0][i]
            rate = [[0.0] * len(xs) for _ in ys]
            for c, cell in enumerate(report["cells"]):
                s = cell["trees"][i]
                rate[ys.index(cell["values"][py])][xs.index(cell["values"][px])] = s["success_rate"] or 0.0
            image = ax.imshow(rate, origin="lower", vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
            for yi in range(len(ys)):
                for xi in range(len(xs)):
                    ax.text(xi, yi, f"{rate[yi][xi]:.0%}", ha="center", va="center", fontsize=9)
            ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
            ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
            ax.set_xlabel(px)
            ax.set_ylabel(py)
            ax.set_title(tree, fontsize=9)
        fig.colorbar(image, ax=axes[0].tolist(), label="success rate")
    else:
        fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
        path = None
        for i, tree in enumerate(trees):
            path, points = totals.points(report, i)
            xs = [x for x, _ in points]
            ss = [s for _, s in points]
            ys = [s["success_rate"] for s in ss]
            err = [[y - s["ci95"][0] for y, s in zip(ys, ss)], [s["ci95"][1] - y for y, s in zip(ys, ss)]]
            if path is None:
                ax.bar([i], ys, yerr=err, capsize=6, label=tree)
            else:
                ax.errorbar(xs, ys, yerr=err, marker="o", capsize=4, label=tree)
        ax.set_ylim(-0.03, 1.03)
        ax.set_ylabel("success rate (95% interval)")
        if path is None:
            ax.set_xticks(range(len(trees)), trees, fontsize=8)
        else:
            ax.set_xlabel(path)
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=min(len(trees), 3), frameon=False)
        ax.grid(alpha=0.3)
    fixed = [f"{p}={v:g}" for p, v in report["variation"]["vary"].items() if not isinstance(v, list)]
    fig.suptitle(f"{report['scene']}: {report['episodes']} episodes per tree"
                 + (" and cell" if report.get("cells") else "") + "".join(f", {f}" for f in fixed), fontsize=10)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, metadata={"Software": None})
    plt.close(fig)
    return buffer.getvalue()
