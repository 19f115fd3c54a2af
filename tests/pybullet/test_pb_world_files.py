"""PyBullet world files from anyone: the saved state's schema, and hundreds of damaged or
crafted files (bytes flipped, cut short, Bullet's blob changed, the checksum made again
as an attacker would): none crashes or hangs btuf; each is restored or one line, exit 2."""

from __future__ import annotations

import base64
import json
import math
import random
from concurrent.futures import ThreadPoolExecutor

import pytest

import treekit  # noqa: F401  (puts the repository and the plugin on sys.path)
from btuf_cli.errors import BtufError
from btuf_cli.running import world as worlds
from btuf_cli.running import world_check

STATE = {
    "bullet": base64.b64encode(b"BULLETd-8V281").decode(), "time": 1.5, "steps": 360,
    "contacts": [[4, 9, 12.5]], "arm_target": [0.0, -0.38, 0.0, -1.466, 0.0, 1.087, 0.785], "finger_target": 0.04,
    "start": {"object": [0.5, 0.0, 0.66]}, "removed": [], "bodies": {},
    "disturb": {"pending": [0], "started": {"Reach": 0.5}, "slipping": []},
}

WRONG = {
    "a NaN arm target": ({"arm_target": [0.0, math.nan, 0, -1, 0, 1, 0.7]}, "arm_target[1] must be a finite number"),
    "an arm target past its limit": ({"arm_target": [0.0, 0, 0, 1.0, 0, 1, 0.7]}, "arm_target[3] must be"),
    "six arm targets": ({"arm_target": [0.0] * 6}, "arm_target must be a list of 7"),
    "a string for the fingers": ({"finger_target": "0.04"}, "finger_target must be a finite number"),
    "fingers wider than open": ({"finger_target": 0.5}, "finger_target must be a finite number from 0 to 0.04"),
    "a time of Infinity": ({"time": math.inf}, "time must be a finite number"),
    "a negative time": ({"time": -1.0}, "time must be a finite number of 0 or more"),
    "steps 1.5": ({"steps": 1.5}, "steps must be a count"),
    "steps true": ({"steps": True}, "steps must be a count"),
    "a contact of strings": ({"contacts": [["4", 9, 1.0]]}, "contacts[0]"),
    "a NaN contact force": ({"contacts": [[4, 9, math.nan]]}, "contacts[0][2] must be a finite number"),
    "a start far away": ({"start": {"object": [0.5, 0.0, 1e9]}}, "start['object'][2] must be a finite number"),
    "a start of another body": ({"start": {"table": [0, 0, 0]}}, "start must be"),
    "the object removed": ({"removed": ["object"]}, "removed must be"),
    "a slip of one number": ({"disturb": {"pending": [], "started": {}, "slipping": [1.0]}}, "disturb.slipping"),
    "a pending disturbance twice": ({"disturb": {"pending": [0, 0], "started": {}, "slipping": []}},
                                    "disturb.pending"),
    "a blob that is not base64": ({"bullet": "not base64!"}, "bullet must be PyBullet's saved state in base64"),
    "an unknown field": ({"gravity": 0}, "unknown field 'gravity'"),
    "no arm target": ({"arm_target": None}, "it has no 'arm_target'"),
}


def test_a_state_as_save_writes_it_passes_the_check():
    from btuf_pybullet import saved

    values = saved.check(STATE)
    assert values["blob"].startswith(b"BULLET") and values["contacts"] == {(4, 9): 12.5}


@pytest.mark.parametrize("name", list(WRONG))
def test_a_wrong_saved_state_is_refused_naming_its_field(name):
    from btuf_pybullet import saved

    change, says = WRONG[name]
    with pytest.raises(BtufError) as caught:
        saved.check({k: v for k, v in {**STATE, **change}.items() if v is not None})
    assert says in str(caught.value) and caught.value.code == 2, str(caught.value)


# --- damaged and crafted files (real physics in child processes) ------------------------------


def forge(doc: dict) -> str:
    """The text an attacker writes: the plain sha256 checksum recomputed, no mark."""
    doc = {k: v for k, v in doc.items() if k not in ("checksum", "mark")}
    doc["checksum"] = worlds._checksum(doc)
    return json.dumps(doc, sort_keys=True, separators=(",", ":"))


def corrupt(text: str, seed: int) -> str:
    """One seeded corruption of a world file's text."""
    rng = random.Random(seed)
    kind = seed % 6  # 0-3: the file's text, 4-5: Bullet's blob (each checked in a child process)
    if kind in (0, 2):  # bytes of the file flipped, the checksum made again where it is still JSON
        data = bytearray(text.encode())
        for _ in range(rng.randint(1, 4)):
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        damaged = data.decode("utf-8", "replace")
        try:
            return forge(json.loads(damaged))
        except (ValueError, TypeError, AttributeError, RecursionError):
            return damaged
    if kind in (1, 3):  # the file cut short
        return text[:rng.randrange(len(text))]
    doc = json.loads(text)
    blob = bytearray(base64.b64decode(doc["state"]["bullet"]))
    if kind == 4:  # bits of Bullet's blob flipped
        for _ in range(rng.randint(1, 8)):
            blob[rng.randrange(len(blob))] ^= 1 << rng.randrange(8)
    else:  # Bullet's blob cut short, or a stretch of it overwritten
        at = rng.randrange(len(blob))
        blob = blob[:at] if rng.random() < 0.5 else blob[:at] + bytes(rng.randrange(256) for _ in range(16)) + blob[at + 16:]
    doc["state"] = dict(doc["state"], bullet=base64.b64encode(bytes(blob)).decode())
    return forge(doc)


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A pick-and-place world file, made by btuf, and the scene it needs."""
    from btuf_cli.cli import run

    from btuf_cli.plugins.registry import load_registry
    from btuf_cli.running.episodes import resolve_scene

    folder = tmp_path_factory.mktemp("world")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("BTUF_CACHE_DIR", str(folder / "cache"))
        assert run(["world", "new", str(folder / "w.json"), "--scene", "pick_place"]) == 0
        _, scene = resolve_scene(load_registry(False), "pybullet", "pick_place")
    return folder, (folder / "w.json").read_text(), scene


def checked(text: str, scene: str) -> str:
    """What `btuf run --world` decides about a file before it restores it: "ok" or the error."""
    try:
        doc = worlds.decode(text, "w.json")
        worlds.fits(doc, "w.json", "pybullet", "pick_place", scene)
        from btuf_pybullet.world import World

        worlds.check_state(World, doc, "w.json")  # the class: its check needs no world
        world_check.check(doc, scene, "w.json")
    except BtufError as exc:
        assert exc.code == 2 and "\n" not in str(exc), str(exc)
        return str(exc)
    return "ok"


def restored_or_refused(made, count: int) -> None:
    """``count`` seeded corruptions of a world file: each restores or is refused in one line."""
    _, text, scene = made
    with ThreadPoolExecutor(2) as pool:  # the children's time is mostly Python's start
        outcomes = list(pool.map(lambda seed: checked(corrupt(text, seed), scene), range(count)))
    crashed = [o for o in outcomes if "crashed a test process" in o]
    assert crashed, "no corruption crashed PyBullet: this test no longer shows the child check's worth"
    assert all(o == "ok" or o.startswith(("w.json: ", "damaged world file w.json: ")) for o in outcomes)
    assert outcomes.count("ok") < len(outcomes)


@pytest.mark.slow
def test_damaged_world_files_are_restored_or_refused(made):
    restored_or_refused(made, 60)  # a third of them reach the child process (about 10 s)


@pytest.mark.acceptance
def test_hundreds_of_damaged_world_files_are_restored_or_refused(made):
    restored_or_refused(made, 300)  # make acceptance (1.5-3.5 min)


@pytest.mark.slow
def test_a_handful_of_crafted_world_files_through_btuf(made, btuf, tmp_path):
    folder, text, scene = made
    btuf("new", "t.toml", check=0)
    btuf("add-action", "t.toml", "FreeArmFromUnderneathTable", check=0)
    seeds = [seed for seed in range(4, 100, 6) if "crashed" in checked(corrupt(text, seed), scene)][:3] + [1, 5]
    for seed in seeds:
        world = tmp_path / f"w{seed}.json"
        world.write_text(corrupt(text, seed))
        before = world.read_bytes()
        for argv in (["run", "t.toml", "--world", world.name, "--max-ticks", "2"], ["world", "set", world.name,
                                                                                     "object.position=0.5,0,0.7"]):
            proc = btuf(*argv)
            assert proc.returncode in (0, 2), (seed, argv, proc.returncode, proc.stderr)
            if proc.returncode == 2:
                assert proc.stderr.startswith("btuf: error: ") and proc.stderr.count("\n") == 1, proc.stderr
                assert world.read_bytes() == before
                break
