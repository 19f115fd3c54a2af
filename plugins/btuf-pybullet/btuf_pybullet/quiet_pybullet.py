"""pybullet without its build-time banner: the C library prints "pybullet build time: …"
on stderr when it is first imported, which scripts reading btuf's stderr do not want.
Import errors still raise as usual.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

import os
import sys


def _load():
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    try:
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


p = _load()
