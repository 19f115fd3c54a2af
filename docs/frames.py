"""A strip of a video's frames, every few seconds, tiled in rows: the tutorial's picture of a
run. Prints the video's frame count and length as JSON, for the text around the picture.

    python docs/frames.py VIDEO.mp4 OUT.png [--every 5] [--columns 4] [--fps 10]
"""

from __future__ import annotations

import argparse
import json

import imageio.v3 as iio
from PIL import Image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("video")
    parser.add_argument("output")
    parser.add_argument("--every", type=float, default=5.0, help="seconds of video between frames")
    parser.add_argument("--columns", type=int, default=4)
    parser.add_argument("--fps", type=float, default=10.0, help="the video's frames per simulated second")
    args = parser.parse_args()
    frames = iio.imread(args.video, index=None)
    step = max(1, round(args.every * args.fps))
    chosen = [Image.fromarray(frame) for frame in frames[::step]]
    width, height = chosen[0].size
    rows = -(-len(chosen) // args.columns)
    strip = Image.new("RGB", (width * args.columns, height * rows), "white")
    for n, frame in enumerate(chosen):
        strip.paste(frame, ((n % args.columns) * width, (n // args.columns) * height))
    strip.save(args.output, optimize=True)
    print(json.dumps({"frames": len(frames), "seconds": round(len(frames) / args.fps, 1), "shown": len(chosen)}))


if __name__ == "__main__":
    main()
