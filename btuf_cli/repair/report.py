"""What a repair tells: each kept edit's command, the goal rates before and after it with
95% Wilson intervals (on the search's seeds and on the fresh ones it was checked on),
the episodes and wall time it cost; as lines for people and as one JSON object."""

from __future__ import annotations

from btuf_cli.repair.evaluate import Score
from btuf_cli.repair.search import Outcome, Step
from btuf_cli.sweeps.report import wilson

STOPS = {
    "target": "the target is reached",
    "budget": "the edit budget is spent",
    "no-candidate": "no candidate edit raises the goal rate",
    "fresh-seeds": "the best candidate did not beat the tree on fresh seeds",
    "declined": "the candidate was not applied",
}


def rate(score: Score) -> dict:
    low, high = wilson(score.successes, score.planned)
    return {"goal_rate": round(score.rate, 6), "ci95": [round(low, 6), round(high, 6)],
            "successes": score.successes, "episodes": score.planned}


def step_json(step: Step) -> dict:
    fresh = sorted(step.fresh_before.results) if step.fresh_before else []
    return {
        "command": step.candidate.command, "source": step.candidate.source,
        "before": rate(step.before), "after": rate(step.after),
        "fresh_seeds": [fresh[0], fresh[-1]] if fresh else None,
        "fresh_before": rate(step.fresh_before) if step.fresh_before else None,
        "fresh_after": rate(step.fresh_after) if step.fresh_after else None,
        "candidates": [{"command": c.command, "source": c.source, "successes": s.successes,
                        "episodes": len(s.results), "stopped": s.stopped} for c, s in step.tried],
        "episodes": step.episodes, "wall_time": round(step.wall_time, 3),
    }


def as_json(outcome: Outcome, about: dict, episodes: int, wall: float) -> dict:
    return {**about, "before": rate(outcome.start), "after": rate(outcome.final), "reached": outcome.reached,
            "stop": outcome.stop, "kept": len(outcome.steps), "steps": [step_json(s) for s in outcome.steps],
            "refused": step_json(outcome.refused) if outcome.refused else None,
            "episodes_spent": episodes, "wall_time": round(wall, 3)}


def shown(data: dict) -> str:
    """``40% (4 of 10; 95% interval 17%–69%)``"""
    low, high = data["ci95"]
    return f"{data['goal_rate']:.0%} ({data['successes']} of {data['episodes']}; 95% interval {low:.0%}–{high:.0%})"


def lines(report: dict) -> list[str]:
    verb = "would make" if report.get("dry_run") else "made"
    kept = report["kept"]
    out = [f"btuf repair {report['tree']}: goal rate {shown(report['before'])} -> {shown(report['after'])}; "
           f"{kept} kept edit{'' if kept == 1 else 's'} {verb}; {STOPS[report['stop']]} "
           f"(target {report['target']:.0%})"]
    for number, step in enumerate(report["steps"], 1):
        out.append(f"  {number}. {step['command']}")
        out += _measures(step)
    if report["refused"]:
        out.append(f"  not kept: {report['refused']['command']}")
        out += _measures(report["refused"])
    out.append(f"  {report['episodes_spent']} episodes spent in {report['wall_time']:.1f} s "
               "(they are not runs of the tree)")
    return out


def _measures(step: dict) -> list[str]:
    out = [f"     goal rate {shown(step['before'])} -> {shown(step['after'])}"]
    if step["fresh_before"]:
        first, last = step["fresh_seeds"]
        out.append(f"     on fresh seeds {first}..{last}: {shown(step['fresh_before'])} -> {shown(step['fresh_after'])}")
    tried = len(step["candidates"])
    out.append(f"     {tried} candidate{'' if tried == 1 else 's'} tried, {step['episodes']} episodes, "
               f"{step['wall_time']:.1f} s")
    return out
