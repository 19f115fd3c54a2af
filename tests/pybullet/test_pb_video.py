"""`btuf run --video`: a real PyBullet run recorded at the video's rate in simulated time,
decoded frame by frame (imageio) to check that the file plays and is as long as the run."""

from __future__ import annotations

import json
import subprocess

import pytest

from btuf_testing import PICK_INSPECT_PLACE, btuf_executable

pytestmark = pytest.mark.slow
iio = pytest.importorskip("imageio.v3")


def btuf(cwd, *args):
    return subprocess.run([btuf_executable(), *map(str, args)], cwd=cwd, capture_output=True, text=True)


@pytest.fixture(scope="module")
def phase3(tmp_path_factory):
    folder = tmp_path_factory.mktemp("video")
    tree = folder / "phase3.toml"
    assert btuf(folder, "new", tree).returncode == 0
    assert btuf(folder, "add-condition", tree, "ObjectPlacedOnTable").returncode == 0
    for skill in PICK_INSPECT_PLACE:
        assert btuf(folder, "add-action", tree, skill).returncode == 0
    assert btuf(folder, "chain", tree, "--at", "1", "--condition", "ObstacleRemoved",
                "--action", "RemoveObstacleWithGripper").returncode == 0
    return tree


@pytest.mark.parametrize("name, camera", [("run.mp4", "wide"), ("run.gif", "close")])
def test_a_phase3_run_plays_back_as_long_as_it_ran(phase3, name, camera):
    fps = 2  # frames per simulated second: few frames keep the test short
    video = phase3.parent / name
    proc = btuf(phase3.parent, "run", phase3, "--scene", "pick_place_obstacle", "--json",
                "--video", video, "--fps", fps, "--camera", camera)
    assert proc.returncode == 0, proc.stderr
    sim_time = json.loads(proc.stdout)["sim_time"]
    assert sim_time > 30
    frames = iio.imread(video, index=None)
    assert abs(len(frames) - (int(sim_time * fps) + 1)) <= 1, (len(frames), sim_time)
    assert frames.shape[1:3] == (240, 320)
    first, last = frames[0][..., :3].astype(int), frames[-1][..., :3].astype(int)
    assert abs(first - last).mean() > 1.0  # the arm moved: the frames are pictures of the run
    assert not list(phase3.parent.glob(".*.partial*"))


def test_videos_need_a_known_camera_suffix_and_rate(phase3):
    folder = phase3.parent
    for args, says in ((["--video", "v.mp4", "--camera", "top"], "--camera 'top'"),
                       (["--video", "v.avi"], "must end in .mp4 or .gif"),
                       (["--video", "v.mp4", "--fps", "nan"], "--fps"),
                       (["--video", phase3.name.replace(".toml", ".mp4"), "--episodes", "2"], "folder")):
        (folder / "v.avi").unlink(missing_ok=True)
        proc = btuf(folder, "run", phase3, *args)
        assert proc.returncode == 2 and says in proc.stderr and proc.stderr.count("\n") == 1, (args, proc.stderr)
        assert not (folder / "v.mp4").exists()
