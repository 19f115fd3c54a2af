"""``--vary PATH=SPEC``, ``--grid PATH=V1,V2,…`` and ``--disturb``: which scene overrides
each episode gets.

Pure and cheap (no simulator imported). A range is drawn per episode from the episode's
seed and the field's path alone, so every tree and every grid cell of a sweep sees the
same value for the same seed (a paired comparison), in any process.
"""

from __future__ import annotations

import itertools
import math
import random
from dataclasses import dataclass

from btuf_cli.errors import BtufError


@dataclass(frozen=True)
class Variation:
    """What the command line asked for: fixed values, ranges, grid axes, disturbances."""

    fixed: tuple[tuple[str, float], ...] = ()
    ranges: tuple[tuple[str, float, float], ...] = ()
    grid: tuple[tuple[str, tuple[float, ...]], ...] = ()
    disturb: tuple[str, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.fixed or self.ranges or self.grid or self.disturb)

    def cells(self) -> list[dict]:
        """The grid's cells ({path: value}), in the order the axes were given; one empty cell without a grid."""
        axes = [path for path, _ in self.grid]
        return [dict(zip(axes, values)) for values in itertools.product(*(v for _, v in self.grid))]

    def overrides(self, seed: int, cell: dict) -> dict | None:
        """The scene overrides of the episode with ``seed`` in grid ``cell`` (None: nothing changes)."""
        out: dict = dict(self.fixed)
        out.update(cell)
        for path, low, high in self.ranges:
            out[path] = draw(seed, path, low, high)
        if self.disturb:
            out["disturb"] = list(self.disturb)
        return out or None

    def as_dict(self) -> dict:
        return {"vary": {p: v for p, v in self.fixed} | {p: [lo, hi] for p, lo, hi in self.ranges},
                "grid": {p: list(v) for p, v in self.grid}, "disturb": list(self.disturb)}


def draw(seed: int, path: str, low: float, high: float) -> float:
    """The value of a range for an episode: the same for the same seed and path, everywhere."""
    return round(random.Random(f"btuf-vary:{seed}:{path}").uniform(low, high), 6)


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise BtufError(f"{where}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise BtufError(f"{where}: {text.strip()!r} is not a finite number")
    return value


def parse(vary: list[str] | None, grid: list[str] | None, disturb: list[str] | None,
          variables: dict | None, simulator: str) -> Variation:
    """Check the options against the simulator's variable fields ({path: (low, high, help)})."""
    vary, grid, disturb = vary or [], grid or [], disturb or []
    if (vary or grid) and not variables:
        raise BtufError(f"simulator {simulator!r} cannot vary scene fields (--vary, --grid)")
    valid = "; variable fields: " + ", ".join(variables or {})
    seen: set[str] = set()
    fixed, ranges, axes = [], [], []
    for option, items in (("--vary", vary), ("--grid", grid)):
        for item in items:
            path, eq, spec = item.partition("=")
            path = path.strip()
            where = f"{option} {item}"
            if not eq or not path or not spec.strip():
                raise BtufError(f"{where}: expected PATH=" + ("VALUE or PATH=LOW..HIGH" if option == "--vary"
                                                               else "V1,V2,...") + valid)
            if path not in variables:
                raise BtufError(f"{where}: unknown scene field {path!r}{valid}")
            if path in seen:
                raise BtufError(f"{where}: {path} is given twice")
            seen.add(path)
            low, high = variables[path][0], variables[path][1]

            def checked(value: float) -> float:
                if not low <= value <= high:
                    raise BtufError(f"{where}: {value:g} is out of range [{low:g}, {high:g}] for {path}")
                return value

            if option == "--grid":
                values = tuple(checked(_number(v, where)) for v in spec.split(","))
                if len(set(values)) != len(values):
                    raise BtufError(f"{where}: a value is given twice")
                axes.append((path, values))
            elif ".." in spec:
                a, _, b = spec.partition("..")
                a, b = checked(_number(a, where)), checked(_number(b, where))
                if a > b:
                    raise BtufError(f"{where}: the low end is above the high end")
                ranges.append((path, a, b))
            elif "," in spec:
                raise BtufError(f"{where}: several values make a grid: use --grid {item}")
            else:
                fixed.append((path, checked(_number(spec, where))))
    if len(axes) > 2:
        raise BtufError("--grid: at most two axes (a picture has two)")
    return Variation(tuple(fixed), tuple(ranges), tuple(axes), tuple(d.strip() for d in disturb))


def simulator_offers(registry, simulator: str):
    """The simulator's class (or factory) attributes: (variables, check_overrides), or
    (None, None) for a simulator that does not vary scenes. Imports the simulator's module."""
    from btuf_cli.running.compile import resolve_factory

    entry = registry.find("simulators", simulator)
    factory = resolve_factory(entry.record.factory if entry.record else entry.factory, f"simulator {simulator!r}")
    return getattr(factory, "variables", None), getattr(factory, "check_overrides", None)


def check(variation: Variation, registry, simulator: str, scene_path: str | None) -> None:
    """Exit 2 now, before any world starts, for a variation the simulator or scene refuses."""
    variables, check_overrides = simulator_offers(registry, simulator)
    if variation.disturb and check_overrides is None:
        raise BtufError(f"simulator {simulator!r} takes no disturbances (--disturb)")
    if check_overrides is None or not variation:
        return
    for cell in variation.cells():  # one sample episode per cell: bounds and disturbances
        check_overrides(scene_path, variation.overrides(0, cell) or {})


def fixed(vary: list[str], registry, simulator: str, scene_path: str | None) -> dict:
    """The scene overrides of ``--vary PATH=VALUE`` for a command that starts one world,
    not episodes (``btuf demo record``): parsed and checked as ``run`` checks them."""
    variables, _ = simulator_offers(registry, simulator)
    variation = parse(vary, None, None, variables, simulator)
    if variation.ranges:
        path, low, high = variation.ranges[0]
        raise BtufError(f"--vary {path}={low:g}..{high:g}: a range draws a value per episode, and this is one "
                        f"world; give one value (--vary {path}=VALUE)")
    check(variation, registry, simulator, scene_path)
    return dict(variation.fixed)
