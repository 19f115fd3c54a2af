"""The documents show what btuf prints now: docs/generate.py (`make docs`) made them, and
`--check` fails when btuf's output changed or a number was edited by hand."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GENERATE = ROOT / "docs" / "generate.py"


def generate(repo: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(GENERATE), "--repo", str(repo), *args], capture_output=True, text=True)


def test_the_documents_are_what_btuf_prints_now():
    """Sessions that take seconds are run again; the slow ones (make demo, sweeps) are
    checked against the fingerprints of the text `make docs` last wrote."""
    proc = generate(ROOT, "--check", "--fast")
    assert proc.returncode == 0, proc.stderr[-4000:]


def copy_docs(tmp_path: Path) -> Path:
    (tmp_path / "docs").mkdir()
    for name in ("README.md", "docs/tutorial.md", "docs/generated.json"):
        shutil.copy(ROOT / name, tmp_path / name)
    return tmp_path


def test_a_number_edited_by_hand_is_found_in_a_slow_session(tmp_path):
    repo = copy_docs(tmp_path)
    assert generate(repo, "--check", "--fast", "docs/tutorial.md").returncode == 0
    tutorial = repo / "docs" / "tutorial.md"
    text = tutorial.read_text()
    ticks = text.split("docs: demo value field trees/subtask3.run.json ticks", 1)[1].split("-->", 1)[1].split("<", 1)[0]
    tutorial.write_text(text.replace(f"-->{ticks}<!-- /docs -->", f"-->{ticks}1<!-- /docs -->", 1))
    proc = generate(repo, "--check", "--fast", "docs/tutorial.md")
    assert proc.returncode == 1
    assert "docs/tutorial.md:demo:" in proc.stderr and "edited by hand" in proc.stderr


def test_stale_output_is_found_and_regenerated_and_wall_times_are_kept(tmp_path):
    (tmp_path / "docs").mkdir()
    doc = tmp_path / "README.md"
    doc.write_text(
        "<!-- docs: s\nbtuf new t.toml >/dev/null\n-->\n"
        "<!-- docs: s -->\n```console\n$ btuf add-action t.toml Wait\nb7\n"
        "$ printf 'SUCCESS (3 ticks, 0.10 s simulated, 0.42 s wall)\\n'\nSUCCESS (3 ticks, 0.10 s simulated, 9.99 s wall)\n```\n"
        "The tree has <!-- docs: s value btuf stats t.toml --json | field - tbtn -->5<!-- /docs --> nodes.\n")
    proc = generate(tmp_path, "--check", "README.md")
    assert proc.returncode == 1 and "-b7" in proc.stderr and "+a1" in proc.stderr
    assert generate(tmp_path, "README.md").returncode == 0
    text = doc.read_text()
    assert "$ btuf add-action t.toml Wait\na1\n" in text and "-->7<!-- /docs --> nodes" in text
    assert "9.99 s wall" in text  # only the wall time differed: the text written is kept
    assert generate(tmp_path, "--check", "README.md").returncode == 0


def test_on_a_machine_with_other_physics_the_text_is_checked_against_its_fingerprints(tmp_path):
    """Where floating point gives other trajectories (other BLAS or libm kernels), the quick
    check runs nothing, and a number edited by hand is still found."""
    import json

    repo = copy_docs(tmp_path)
    recorded = json.loads((repo / "docs" / "generated.json").read_text())
    (repo / "docs" / "generated.json").write_text(json.dumps({**recorded, "physics": "another machine"}))
    readme = repo / "README.md"
    assert generate(repo, "--check", "--fast", "README.md").returncode == 0
    text = readme.read_text()
    ticks = re.search(r"SUCCESS \((\d+) ticks", text).group(1)  # the first run's, in the run session
    readme.write_text(text.replace(f"SUCCESS ({ticks} ticks", f"SUCCESS ({int(ticks) + 1} ticks", 1))
    proc = generate(repo, "--check", "--fast", "README.md")
    assert proc.returncode == 1 and "physics" in proc.stderr and "README.md:run:1" in proc.stderr


def test_a_document_edited_while_its_sessions_run_keeps_the_edit(tmp_path):
    (tmp_path / "docs").mkdir()
    doc = tmp_path / "README.md"
    doc.write_text("<!-- docs: s -->\n```console\n$ btuf new t.toml\nstale\n```\n"
                   "<!-- docs: s\nprintf 'typed meanwhile\\n' >> \"$REPO/README.md\"\n-->\n")
    proc = generate(tmp_path, "README.md")
    assert proc.returncode == 1 and "README.md changed while the sessions ran; nothing was written" in proc.stderr
    assert doc.read_text().endswith("-->\ntyped meanwhile\n") and "\nstale\n" in doc.read_text()
    assert not (tmp_path / "docs" / "generated.json").exists()
