"""``btuf init-plugin``: a new plugin package made from the example plugins btuf ships.

The examples are read at run time from where they are installed (``btuf_cli/sharing/examples``,
package data of the wheel; in a checkout, links to ``plugins/btuf-example`` and
``plugins/btuf-example-pybullet``), so a new plugin is always what the examples are: they
cannot drift apart. Only names change, consistently: the distribution (``btuf-example`` →
``btuf-NAME``), the package (``btuf_example`` → ``btuf_NAME``), and the plugin's name (the
entry point's key, and ``example:Knock`` in its test and README).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from btuf_cli.errors import BtufError
from btuf_cli.sharing import newfolder

EXAMPLES = Path(__file__).resolve().parent / "examples"


@dataclass(frozen=True)
class Template:
    """An example plugin: its folder, and the names that a new plugin's replace."""

    distribution: str
    package: str
    plugin: str


TEMPLATES = {
    "null": Template("btuf-example", "btuf_example", "example"),
    "pybullet": Template("btuf-example-pybullet", "btuf_example_pybullet", "push"),
}
NAME = re.compile(r"^[a-z][a-z0-9_]{0,39}\Z")
RESERVED = ("builtin", "learned", "pybullet", "example", "push")
_SKIP = re.compile(r"(^|/)(__pycache__|build|dist|[^/]*\.egg-info|\.[^/]*)(/|$)|\.pyc\Z")


def example_files(template: Template) -> dict:
    """The example's files (relative path → text), without what a build or a run left there."""
    root = EXAMPLES / template.distribution
    if not root.is_dir():
        raise BtufError(f"the example plugin {template.distribution} is not installed with btuf ({root}): "
                        "reinstall btuf-cli")
    found = {}
    for folder, folders, names in os.walk(root, followlinks=True):
        folders.sort()
        for name in sorted(names):
            path = Path(folder) / name
            relative = path.relative_to(root).as_posix()
            if not _SKIP.search(relative):
                found[relative] = path.read_text(encoding="utf-8")
    return found


def renamed(text: str, template: Template, name: str) -> str:
    """``text`` with the example's names replaced by the new plugin's."""
    distribution, package = "btuf-" + name.replace("_", "-"), "btuf_" + name
    text = text.replace(f"plugins/{template.distribution}", ".")  # its folder in btuf's repository
    text = text.replace(template.distribution, distribution).replace(template.package, package)
    text = re.sub(rf'\b{template.plugin} = ("?){package}\b', rf"{name} = \g<1>{package}", text)  # the entry point
    text = re.sub(rf'(?m)^PLUGIN = "{template.plugin}"', f'PLUGIN = "{name}"', text)  # its test
    text = re.sub(rf"\b{template.plugin}:(?=[A-Z])", f"{name}:", text)  # example:Knock
    return re.sub(r"\[([^\]]+)\]\((?:\.\./)+[^)]*\)", r"\1", text)  # links into btuf's repository


def plan(name: str, simulator: str, registry) -> tuple[Template, dict]:
    """The template and the new package's files (relative path → bytes)."""
    if not NAME.match(name):
        raise BtufError(f"{name!r} is no plugin name: lowercase letters, digits and _, starting with a letter "
                        "(the package becomes btuf_NAME, the distribution btuf-NAME)")
    if name in RESERVED or any(p.name == name for p in registry.plugins):
        raise BtufError(f"a plugin named {name!r} is installed or shipped with btuf already; choose another name")
    template = TEMPLATES.get(simulator)
    if template is None:
        raise BtufError(f"--simulator {simulator!r}: init-plugin starts from the example for "
                        f"{' or '.join(TEMPLATES)}")
    files = {}
    for relative, text in example_files(template).items():
        target = renamed(relative, template, name)
        files[target] = renamed(text, template, name).encode("utf-8")
    readme = files.get("README.md", b"").decode("utf-8")
    note = (f"\n*Made by `btuf init-plugin {name} --simulator {simulator}` from btuf's example plugin "
            f"{template.distribution}: rename the skill and the condition, then build on them.*\n")
    title, _, rest = readme.partition("\n")
    files["README.md"] = (title + "\n" + note + rest).encode("utf-8")
    return template, files


def write(folder: Path, name: str, simulator: str, registry) -> dict:
    """Write the new plugin package into ``folder`` (new or empty, all at once)."""
    newfolder.check(folder)
    _, files = plan(name, simulator, registry)
    newfolder.write(folder, files)
    return files
