"""Small real media files for tests (importable from any test: ``tests`` is on pythonpath)."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np


def write_test_video(path: Path, n_frames: int = 20, fps: int = 10) -> Path:
    """Write a real 64x48 H.264 video of ``n_frames`` grey frames (frame i has value 10 i)."""
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=fps)
        s.width, s.height, s.pix_fmt = 64, 48, "yuv420p"
        for i in range(n_frames):
            img = np.full((48, 64, 3), 10 * i, dtype=np.uint8)
            for p in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
    return path
