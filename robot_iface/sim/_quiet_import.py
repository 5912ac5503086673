"""Import pybullet without its build-time banner on stderr (it would clutter CLI errors)."""

from __future__ import annotations

import contextlib
import os
import sys


def _import_pybullet_quietly() -> None:
    if "pybullet" in sys.modules:
        return
    try:
        sys.stderr.flush()
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        import pybullet

        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), fd)
            try:
                import pybullet  # noqa: F401
            finally:
                with contextlib.suppress(OSError, AttributeError):
                    import ctypes

                    ctypes.CDLL(None).fflush(None)
    finally:
        os.dup2(saved, fd)
        os.close(saved)


_import_pybullet_quietly()
