"""Sharing a tree: learned skills found beside the tree, `btuf requires`, bundles
(`pack`/`unpack`, hostile ones refused), and what a run says about a missing need."""

from __future__ import annotations

import json
import os
import subprocess

import pytest

from btuf_testing import btuf_executable
from test_learning import demo_text


def btuf(cwd, *args, env=None):
    return subprocess.run([btuf_executable(), *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          env=dict(os.environ, **(env or {})))


@pytest.fixture(scope="module")
def taught(tmp_path_factory) -> str:
    """The text of a learned-skill file Reach, taught once from a synthetic demonstration,
    for the null simulator (which lists it but cannot execute it: no physics here)."""
    folder = tmp_path_factory.mktemp("teach")
    (folder / "d.jsonl").write_text(demo_text())
    proc = btuf(folder, "teach", "Reach", "d.jsonl", "--achieves", "Reached",
                env={"BTUF_CACHE_DIR": str(folder / "cache")})
    assert proc.returncode == 0, proc.stderr
    return (folder / "skills" / "Reach.toml").read_text().replace('simulator = "pybullet"', 'simulator = "null"')


@pytest.fixture
def project(tmp_path, taught):
    """proj/t.toml with a Reach leaf, proj/skills/Reach.toml beside it; elsewhere/ is empty."""
    proj = tmp_path / "proj"
    (proj / "skills").mkdir(parents=True)
    (proj / "skills" / "Reach.toml").write_text(taught)
    assert btuf(proj, "new", "t.toml").returncode == 0
    assert btuf(proj, "add-action", "t.toml", "Reach").stdout == "a1\n"
    (tmp_path / "elsewhere").mkdir()
    return proj


# --- learned skills beside the tree -------------------------------------------------


def test_skills_beside_the_tree_are_found_from_any_folder(project, taught):
    elsewhere = project.parent / "elsewhere"
    assert btuf(elsewhere, "add-action", "../proj/t.toml", "Reach").stdout == "a2\n"
    listed = btuf(elsewhere, "skills", "--json")  # no tree: only ./skills/ and BTUF_SKILLS_PATH
    assert "Reach" not in [s["name"] for s in json.loads(listed.stdout)["actions"]]
    checked = btuf(elsewhere, "check", "../proj/t.toml", "--simulator", "null")
    assert "unknown-leaf" not in checked.stdout + checked.stderr
    # A run (its worker processes too) builds the leaf from the tree's skills/: the null world
    # has no physics to execute it, which it says, rather than that the skill is unknown.
    for jobs in ("1", "2"):
        run = btuf(elsewhere, "run", "../proj/t.toml", "--simulator", "null", "--episodes", "2", "--jobs", jobs)
        assert "cannot execute learned skills" in run.stderr and "unknown" not in run.stderr, run.stderr


def test_the_skills_beside_the_tree_come_before_the_current_folders(project, taught):
    elsewhere = project.parent / "elsewhere"
    (elsewhere / "skills").mkdir()
    (elsewhere / "skills" / "Reach.toml").write_text(taught.replace("Learned from", "Other, learned from"))
    shown = btuf(elsewhere, "--no-plugins", "skills", "--json")
    assert "Other" in [s for s in json.loads(shown.stdout)["actions"] if s["name"] == "Reach"][0]["description"]
    code = ("import sys; sys.argv = ['btuf', 'check', '../proj/t.toml', '--simulator', 'null']\n"
            "from btuf_cli.cli import run; run()\n"
            "from btuf_cli.learning import skillfile; print(*skillfile.folders(), sep='\\n')")
    proc = subprocess.run([os.sys.executable, "-c", code], cwd=elsewhere, capture_output=True, text=True)
    assert proc.stdout.splitlines()[-2:] == [str(project / "skills"), str(elsewhere / "skills")], proc.stderr


# --- requires, and what a run says is missing --------------------------------------------


def test_requires_lists_plugins_learned_skills_and_scenes(project):
    import hashlib

    (project / "custom.toml").write_text("# a scene file of the null world\n")
    assert btuf(project, "add-action", "t.toml", "Wait").stdout == "a2\n"
    assert btuf(project, "remove", "t.toml", "a1").returncode == 0
    assert btuf(project, "run", "t.toml", "--simulator", "null", "--scene", "custom.toml").returncode == 0
    assert btuf(project, "add-action", "t.toml", "Reach").stdout == "a3\n"
    before = (project / "t.toml").read_bytes()
    proc = btuf(project.parent / "elsewhere", "requires", "../proj/t.toml", "--json")
    assert proc.returncode == 0, proc.stderr
    needs = json.loads(proc.stdout)
    assert [(p["plugin"], p["distribution"], p["spec"], p["leaves"]) for p in needs["plugins"]] == [
        ("builtin", "btuf-cli", ">=0.1", ["a2"])]
    skill = needs["skills"][0]
    assert (skill["name"], skill["leaves"], skill["simulator"], skill["installed"]) == ("Reach", ["a3"], "null", True)
    assert skill["sha256"] == hashlib.sha256((project / "skills" / "Reach.toml").read_bytes()).hexdigest()
    scene = needs["scenes"][0]
    assert (scene["scene"], scene["simulator"], scene["plugin"]) == ("custom.toml", "null", None)
    assert scene["sha256"] == hashlib.sha256(b"# a scene file of the null world\n").hexdigest()
    lines = btuf(project, "requires", "t.toml").stdout.splitlines()
    assert lines[0] == "plugin builtin: btuf-cli 0.1.0, needs >=0.1 (leaves a2)"
    assert lines[1].startswith("learned skill Reach: ") and lines[1].endswith("(leaves a3)")
    assert lines[2].startswith("scene custom.toml (null): file ")
    assert (project / "t.toml").read_bytes() == before


def test_a_missing_learned_skill_says_to_unpack_or_teach_it(project):
    (project / "skills" / "Reach.toml").unlink()
    for args in (["run", "t.toml", "--simulator", "null"], ["check", "t.toml", "--simulator", "null"]):
        proc = btuf(project, *args)
        assert proc.returncode in (1, 2)
        assert "learned skill Reach missing (the tree's leaf a1 Reach needs it): unpack the bundle or " \
               "teach it" in proc.stdout + proc.stderr, proc.stdout + proc.stderr
    proc = btuf(project, "requires", "t.toml")
    assert proc.returncode == 1 and "learned skill Reach: missing: unpack the bundle or teach it" in proc.stdout


# --- bundles -----------------------------------------------------------------------------


def listing(folder):
    return sorted((str(p.relative_to(folder)), p.is_file() and p.read_bytes()) for p in folder.rglob("*"))


def test_pack_then_unpack_elsewhere_gives_the_same_files(project):
    (project / "custom.toml").write_text("# a scene file of the null world\n")
    assert btuf(project, "add-action", "t.toml", "Wait").returncode == 0
    assert btuf(project, "remove", "t.toml", "a1").returncode == 0
    assert btuf(project, "run", "t.toml", "--simulator", "null", "--scene", "custom.toml").returncode == 0
    assert btuf(project, "add-action", "t.toml", "Reach").returncode == 0
    proc = btuf(project, "pack", "t.toml", "-o", "t.btuf", "--with-history")
    assert proc.returncode == 0, proc.stderr
    again = btuf(project, "pack", "t.toml", "-o", "t2.btuf", "--with-history")
    assert (project / "t.btuf").read_bytes() == (project / "t2.btuf").read_bytes()  # deterministic
    elsewhere = project.parent / "elsewhere"
    proc = btuf(elsewhere, "unpack", "../proj/t.btuf", "-d", "got")
    assert proc.returncode == 0 and proc.stdout == "got/t.toml\n", proc.stderr
    got = elsewhere / "got"
    assert (got / "t.toml").read_bytes() == (project / "t.toml").read_bytes()
    assert (got / "skills" / "Reach.toml").read_bytes() == (project / "skills" / "Reach.toml").read_bytes()
    assert (got / ".t.toml.history").read_bytes() == (project / ".t.toml.history").read_bytes()
    assert (got / "t.xml").read_text().startswith("<?xml")
    manifest = json.loads((got / "manifest.json").read_text())
    assert manifest["btuf"] == "0.1.0" and manifest["software"]["btuf-cli"] == "0.1.0"
    assert set(manifest["files"]) == {"t.toml", "skills/Reach.toml", ".t.toml.history", "t.xml", "scenes/custom.toml"}
    assert (got / "scenes" / "custom.toml").read_bytes() == (project / "custom.toml").read_bytes()
    assert "its runs used the scene got/scenes/custom.toml" in proc.stderr
    needs = json.loads(btuf(elsewhere, "requires", "got/t.toml", "--json").stdout)
    assert needs["scenes"][0]["file"] == "got/scenes/custom.toml" and needs["scenes"][0]["installed"]
    assert needs["skills"][0]["file"] == str(got / "skills" / "Reach.toml")
    # the unpacked tree finds its skill from any folder, and its log replays
    assert btuf(elsewhere, "add-action", "got/t.toml", "Reach").returncode == 0
    assert btuf(elsewhere, "log", "got/t.toml").stdout.count("\n") >= 3
    # unpack never writes into a folder with something in it
    proc = btuf(elsewhere, "unpack", "../proj/t.btuf", "-d", "got")
    assert proc.returncode == 2 and "is not empty" in proc.stderr


def test_pack_with_a_world_file(project):
    assert btuf(project, "--no-plugins", "new", "n.toml").returncode == 0
    assert btuf(project, "add-action", "n.toml", "Wait").returncode == 0
    assert btuf(project, "run", "n.toml", "--simulator", "null", "--world", "w.json").returncode == 0
    assert btuf(project, "pack", "n.toml", "-o", "n.btuf", "--with-world", "w.json").returncode == 0
    assert btuf(project, "unpack", "n.btuf").returncode == 0
    assert (project / "n" / "w.json").read_bytes() == (project / "w.json").read_bytes()
    assert btuf(project, "run", "n/n.toml", "--world", "n/w.json").returncode == 0
    proc = btuf(project, "pack", "n.toml", "-o", "bad.btuf", "--with-world", "n.toml")
    assert proc.returncode == 2 and "not a btuf world file" in proc.stderr and not (project / "bad.btuf").exists()


@pytest.fixture
def good_bundle(tmp_path, taught):
    """The members of a good bundle of a small tree with a learned skill, to spoil in tests."""
    import zipfile

    (tmp_path / "skills").mkdir()
    (tmp_path / "skills" / "Reach.toml").write_text(taught)
    assert btuf(tmp_path, "new", "t.toml").returncode == 0
    assert btuf(tmp_path, "add-action", "t.toml", "Reach").returncode == 0
    assert btuf(tmp_path, "pack", "t.toml", "-o", "t.btuf").returncode == 0
    with zipfile.ZipFile(tmp_path / "t.btuf") as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    (tmp_path / "t.btuf").unlink()
    (tmp_path / "in").mkdir()
    return members


def zipped(members: dict, manifest: dict | None = None, fix=True, infos=()) -> bytes:
    """A bundle of ``members``, its manifest's ``files`` made to fit them (unless not ``fix``)."""
    import hashlib
    import io
    import zipfile

    members = dict(members)
    doc = manifest or json.loads(members[MANIFEST])
    if fix:
        doc["files"] = {n: {"sha256": hashlib.sha256(d).hexdigest(), "size": len(d)}
                        for n, d in members.items() if n != MANIFEST}
    members[MANIFEST] = json.dumps(doc).encode()
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
        for info, data in infos:
            archive.writestr(info, data)
    return buffer.getvalue()


MANIFEST = "manifest.json"


def _special(name: str, kind=None):
    """A member that unpacks as a symbolic link (or another kind of file: a FIFO, a device)."""
    import stat
    import zipfile

    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = ((kind or stat.S_IFLNK) | 0o777) << 16
    return info


def _lie(data: bytes, name: str, size: int) -> bytes:
    """The zip ``data`` with member ``name``'s uncompressed size declared as ``size``."""
    import struct

    out = bytearray(data)
    raw = name.encode()
    at = 0
    while (at := out.find(b"PK\x03\x04", at)) != -1:
        if out[at + 30: at + 30 + len(raw)] == raw:
            out[at + 22: at + 26] = struct.pack("<I", size)
        at += 4
    at = 0
    while (at := out.find(b"PK\x01\x02", at)) != -1:
        if out[at + 46: at + 46 + len(raw)] == raw:
            out[at + 24: at + 28] = struct.pack("<I", size)
        at += 4
    return bytes(out)


def _spoiled(members: dict):
    """(name, bundle bytes, what the one-line error says) for each hostile bundle."""
    manifest = json.loads(members[MANIFEST])
    tree = members["t.toml"]
    zeros = b"\0" * (2 * 2**20)
    yield "zip slip", zipped({**members, "../evil.toml": tree}), "leads outside the folder"
    yield "deep slip", zipped({**members, "skills/../../evil.toml": tree}), "leads outside the folder"
    yield "absolute", zipped({**members, "/tmp/evil.toml": tree}), "has an absolute path"
    yield "link", zipped(members, infos=[(_special("skills/Link.toml"), b"/etc/passwd")]), "is a symbolic link"
    import stat

    yield "fifo", zipped(members, infos=[(_special("pipe.json", stat.S_IFIFO), b"")]), "is not a plain file"
    yield "folder", zipped({**members, "bin/run.sh": b"rm -rf /"}), "is no member a bundle has"
    yield "twice", zipped(members, infos=[(zipfile_info("t.toml"), tree)]), "is there twice"
    yield "member over the limit", _lie(zipped({**members, "big.json": b"{}"}), "big.json", 65 * 2**20), \
        "larger than 64 MB"
    many = {f"m{i}.json": b"{}" for i in range(3)}
    data = zipped({**members, **many})
    for name in many:
        data = _lie(data, name, 60 * 2**20)
    yield "total over the limit", data, "larger than 128 MB together"
    yield "bomb", _lie(zipped({**members, "bomb.json": zeros}), "bomb.json", 1000), \
        "'bomb.json' does not decompress to what it declares"
    yield "not in the manifest", zipped({**members, "extra.json": b"{}"}, fix=False), "is not in the manifest"
    spoiled = dict(members, **{"t.toml": tree.replace(b'name = "t"', b'name = "u"')})
    yield "fingerprint", zipped(spoiled, fix=False), "does not match the manifest"
    gone = {k: v for k, v in members.items() if k != "t.xml"}
    yield "listed, not there", zipped(gone, fix=False), "the manifest lists 't.xml'"
    newer = json.loads(json.dumps(manifest))
    newer["requires"]["plugins"] = [{"plugin": "builtin", "distribution": "btuf-cli", "spec": ">=99.0"}]
    yield "version", zipped(members, newer), "needs plugin builtin >=99.0, but 0.1.0 is installed"
    yield "not a tree", zipped({**members, "t.toml": b"format = [1\n"}), "not valid TOML"
    yield "not a zip", b"PK\x03\x04 nothing", "not a btuf bundle"


def zipfile_info(name):
    import zipfile

    return zipfile.ZipInfo(name)


def test_hostile_bundles_are_refused_in_one_line_and_nothing_is_written(good_bundle, tmp_path):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns of the duplicate name it is asked to write
        cases = list(_spoiled(good_bundle))
    before = listing(tmp_path)
    for name, data, says in cases:
        bundle = tmp_path / "in" / "x.btuf"
        bundle.write_bytes(data)
        before = listing(tmp_path)
        proc = btuf(tmp_path, "unpack", "in/x.btuf", "-d", "out")
        assert proc.returncode == 2, (name, proc.stderr)
        assert proc.stderr.startswith("btuf: error: in/x.btuf") and proc.stderr.count("\n") == 1, (name, proc.stderr)
        assert says in proc.stderr, (name, proc.stderr)
        assert listing(tmp_path) == before, name
    bundle.write_bytes(zipped(good_bundle))  # the same members, well made, unpack
    assert btuf(tmp_path, "unpack", "in/x.btuf", "-d", "out").returncode == 0


def test_a_plugin_missing_where_the_bundle_is_unpacked_is_named_with_its_pip_command(tmp_path):
    from btuf_testing import make_dist

    site = tmp_path / "site"
    site.mkdir()
    make_dist(site, "btuf_knocker", '''
        from btuf_cli.api import Skill, hookimpl

        @hookimpl
        def btuf_register_skills(register):
            register(Skill("Knock", "Knock.", "btuf_knocker:nothing", simulators=("null",)))
    ''', "knocker")
    here = {"PYTHONPATH": f"{site}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    assert btuf(tmp_path, "new", "t.toml", env=here).returncode == 0
    assert btuf(tmp_path, "add-action", "t.toml", "Knock", env=here).returncode == 0
    assert btuf(tmp_path, "pack", "t.toml", "-o", "t.btuf", env=here).returncode == 0
    there = {"BTUF_CACHE_DIR": str(tmp_path / "another-cache")}  # a machine that never saw the plugin
    proc = btuf(tmp_path, "unpack", "t.btuf", "-d", "got", env=there)
    assert proc.returncode == 0 and "still to install: plugin knocker: pip install 'btuf_knocker>=0.3'" in proc.stderr
    proc = btuf(tmp_path, "run", "got/t.toml", "--simulator", "null", env=there)
    assert proc.returncode == 2 and proc.stderr == (
        "btuf: error: plugin 'knocker' is not installed (the tree's leaf a1 Knock needs it); it comes with "
        "the distribution btuf_knocker: pip install 'btuf_knocker>=0.3'\n")
    proc = btuf(tmp_path, "requires", "got/t.toml", env=there)
    assert proc.returncode == 1 and "plugin knocker: not installed: pip install 'btuf_knocker>=0.3'" in proc.stdout


def test_an_unpack_that_fails_while_writing_leaves_nothing(good_bundle, tmp_path, monkeypatch):
    from btuf_cli.sharing import newfolder
    from btuf_testing import run_btuf

    (tmp_path / "in" / "x.btuf").write_bytes(zipped(good_bundle))
    monkeypatch.chdir(tmp_path)
    before = listing(tmp_path)

    def full_disk(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(newfolder.os, "rename", full_disk)
    code, out, err = run_btuf("unpack", "in/x.btuf", "-d", "out")
    assert code == 2 and err == "btuf: error: out: cannot write it: No space left on device\n"
    assert listing(tmp_path) == before
