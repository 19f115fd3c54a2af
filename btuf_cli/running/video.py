"""Videos of runs (``btuf run --video FILE.mp4|.gif``): pictures from the simulator's
``frame`` hook at the video's rate in *simulated* time, encoded as they come.

A frame is taken when the simulated clock has reached the next frame's time, never per
physics step, so a 30 s run at 10 fps renders 300 pictures whatever the tick rate. The
encoder is imageio (MP4 through the ffmpeg binary its ``imageio-ffmpeg`` wheel ships,
GIF through Pillow), imported only here: ``pip install 'btuf-cli[video]'``.
"""

from __future__ import annotations

from pathlib import Path

from btuf_cli.document import store
from btuf_cli.errors import BtufError

FORMATS = (".mp4", ".gif")
INSTALL = "pip install 'btuf-cli[video]' (imageio, imageio-ffmpeg and Pillow)"


def check_path(path: Path, folder: bool) -> None:
    """A video file (``.mp4``/``.gif``), or with several episodes a folder of them."""
    if folder:
        if (path.exists() and not path.is_dir()) or path.suffix.lower() in FORMATS:
            raise BtufError(f"--video {path}: with --episodes, give a folder (one video per seed, seed-N.mp4)")
        return
    if path.suffix.lower() not in FORMATS:
        raise BtufError(f"--video {path}: must end in .mp4 or .gif")
    if path.is_dir():
        raise BtufError(f"--video {path}: is a folder; give a file ending in .mp4 or .gif")


def check_available() -> None:
    try:
        import imageio  # noqa: F401
    except ImportError:
        raise BtufError(f"--video needs imageio: {INSTALL}") from None


def check_simulator(sim, simulator: str, camera: str) -> None:
    frame = getattr(sim, "frame", None)
    if not callable(frame):
        raise BtufError(f"simulator {simulator!r} cannot take pictures for a video (it has no frame hook)")
    cameras = getattr(sim, "cameras", None)
    if cameras and camera not in cameras:
        raise BtufError(f"--camera {camera!r}: simulator {simulator!r} has {', '.join(cameras)}")


class Video:
    """``on_tick`` for the engine: a frame each ``1/fps`` simulated seconds, then ``close``."""

    def __init__(self, sim, path: Path, fps: float, camera: str, size: tuple[int, int] = (320, 240)):
        import imageio.v2 as imageio

        self.sim, self.path, self.fps, self.camera, self.size = sim, Path(path), fps, camera, size
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # Written beside the target and renamed at the end: a reader never sees half a video.
        self.partial = store.fresh_beside(self.path)
        if self.path.suffix.lower() == ".gif":
            self.writer = imageio.get_writer(self.partial, mode="I", duration=1000.0 / fps, loop=0)
        else:
            self.writer = imageio.get_writer(self.partial, fps=fps, codec="libx264", quality=7,
                                             macro_block_size=8, ffmpeg_log_level="error")
        self.start = float(getattr(sim, "time", 0.0))
        self.next = 0.0
        self.frames = 0

    def __call__(self, tick: int, final: bool = False) -> None:
        elapsed = float(getattr(self.sim, "time", 0.0)) - self.start
        while elapsed + 1e-9 >= self.next or (final and self.frames == 0):
            self.take()
            self.next += 1.0 / self.fps
            if final:
                break

    def take(self) -> None:
        import numpy

        width, height, rgb = self.sim.frame(self.camera, *self.size)
        self.writer.append_data(numpy.frombuffer(rgb, dtype=numpy.uint8).reshape(height, width, 3))
        self.frames += 1

    def close(self) -> None:
        self.writer.close()
        try:
            store.install(str(self.partial), self.path)
        finally:
            store.drop_fresh(self.partial)

    def discard(self) -> None:
        try:
            self.writer.close()
        finally:
            store.drop_fresh(self.partial)
