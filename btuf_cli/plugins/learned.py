"""btuf's built-in plugin for learned skills: every learned-skill file in the skill folders
(./skills/, then BTUF_SKILLS_PATH) becomes a skill like any other.

A file is data: it is parsed and checked, never executed. A file that fails to load is
skipped with a warning, so it never breaks another command. Running one asks the run's
simulator to execute it (``sim.learned_skill(skill, **params)``): the simulator knows its
robot, btuf knows the file.
"""

from __future__ import annotations


from btuf_cli.api import Param, Skill, hookimpl
from btuf_cli.errors import BtufError
from btuf_cli.text import say

PLUGIN = "learned"


class LearnedFactory:
    """The factory of one learned skill: reads its file when a run builds the tree and hands
    it to the simulator's ``learned_skill``."""

    def __init__(self, path: str, name: str):
        self.path = path
        self.name = name

    def __call__(self, sim, **params):
        from btuf_cli.learning import skillfile

        build = getattr(sim, "learned_skill", None)
        if not callable(build):
            raise BtufError(f"the simulator {type(sim).__name__} cannot execute learned skills "
                            f"(it has no learned_skill method): {self.name} from {self.path}")
        doc = skillfile.read(self.path)
        return build(doc, **params)


def loaded(cwd: str | None = None) -> tuple[list[tuple[str, dict]], list[str]]:
    """(path, document) of every learned-skill file that loads, first of a name wins; and
    one warning per file that does not."""
    from btuf_cli.learning import skillfile

    good, warnings, seen = [], [], {}
    for path in skillfile.files(cwd):
        try:
            doc = skillfile.read(path)
        except BtufError as exc:
            warnings.append(f"learned skill skipped: {exc}")
            continue
        if doc["name"] in seen:
            warnings.append(f"learned skill skipped: {path}: {doc['name']} is already learned in {seen[doc['name']]}")
            continue
        seen[doc["name"]] = path
        good.append((str(path), doc))
    return good, warnings


def skill_of(path: str, doc: dict) -> Skill:
    seconds = doc["primitive"]["execution_time"]
    return Skill(
        name=doc["name"],
        description=f"{doc['description']} [{path}]",
        factory=LearnedFactory(path, doc["name"]),
        params=(
            Param("speed", float, 1.0, "motion speed scale (1.0 = as demonstrated)", min=0.05),
            Param("timeout", float, float(round(2 * seconds + 10)), "give up after this many simulated seconds"),
        ),
        simulators=(doc["simulator"],),
        requires=tuple(doc.get("requires", ())),
        achieves=tuple(doc.get("achieves", ())),
        violates=tuple(doc.get("violates", ())),
    )


def watched(cwd: str | None = None) -> list[str]:
    """What the registry cache must notice: the skill folders and the files in them."""
    from btuf_cli.learning import skillfile

    return [str(f) for f in skillfile.folders(cwd)] + [str(f) for f in skillfile.files(cwd)]


@hookimpl
def btuf_register_skills(register):
    good, warnings = loaded()
    for message in warnings:
        say(f"btuf: warning: {message}")
    for path, doc in good:
        register(skill_of(path, doc))
