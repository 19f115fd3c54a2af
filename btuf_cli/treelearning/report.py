"""What `btuf learn --explain` prints and `--json` gives: every segment of every
demonstration (time span, facts changed, the skill chosen and why, the alternatives) and
the plan that became the tree."""

from __future__ import annotations

from btuf_cli.text import printable


def _span(samples, seg) -> tuple[float, float]:
    t0 = samples[0].t
    return round(samples[seg.start].t - t0, 3), round(samples[seg.until].t - t0, 3)


def _changed(seg) -> list[str]:
    return sorted(seg.made_true) + [f"!{f}" for f in sorted(seg.made_false)]


def segment_json(samples, seg) -> dict:
    start, end = _span(samples, seg)
    return {"from": start, "to": end, "made_true": sorted(seg.made_true), "made_false": sorted(seg.made_false),
            "skill": seg.chosen.name if seg.chosen else None,
            "plugin": seg.chosen.entry.plugin if seg.chosen else None, "params": dict(seg.params),
            "why": seg.why, "alternatives": [{"skill": n, "why": w} for n, w in seg.alternatives],
            "refused": [{"skill": n, "why": w} for n, w in seg.refused] if seg.chosen is None or seg.taught else [],
            "taught": seg.taught}


def as_json(lesson) -> dict:
    return {
        "simulator": lesson.simulator, "scene": lesson.scene,
        "demos": [{"file": s.demo.where, "sha256": s.demo.sha256,
                   "segments": [segment_json(s.samples, seg) for seg in s.segments]} for s in lesson.shown],
        "goal": list(lesson.goal), "goal_conditions": list(lesson.conditions),
        "plan": [{"skill": it.skill.name, "plugin": it.skill.entry.plugin, "chained_for": it.chain_for,
                  "demos": sorted(it.steps)} for it in lesson.items],
    }


def table(lesson) -> list[str]:
    """The segmentation as lines of text, one block per demonstration."""
    lines = []
    for s in lesson.shown:
        count = len(s.segments)
        lines.append(f"{printable(s.demo.where)}: {count} segment{'s' if count != 1 else ''}")
        for seg in s.segments:
            start, end = _span(s.samples, seg)
            skill = seg.chosen.name if seg.chosen else "(no skill explains it)"
            params = "".join(f" {k}={v}" for k, v in sorted(seg.params.items()))
            lines.append(f"  {start:6.2f}–{end:6.2f} s  {', '.join(_changed(seg)) or '-'}")
            lines.append(f"      → {skill}{params}: {seg.why}" if seg.chosen else f"      → {skill}")
            for name, why in seg.alternatives:
                lines.append(f"        also fits {name}: {why}")
            if seg.chosen is None:
                for name, why in seg.refused:
                    lines.append(f"        not {name}: {why}")
    if lesson.items:
        lines.append(f"goal: {', '.join(lesson.goal)}; checked by the goal fallback: {', '.join(lesson.conditions)}")
        plain = [it.skill.name + (f" (chained for {it.chain_for})" if it.chain_for else "") for it in lesson.items]
        lines.append("actions: " + ", ".join(plain))
    return lines
