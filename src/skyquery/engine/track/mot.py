"""MOTChallenge text files: detections in, tracks out.

A MOTChallenge row is ``frame,id,x,y,w,h,score,...`` with ``x, y`` the top-left corner and
``w, h`` the size, in pixels; frames count from 1. Detection files have ``id = -1``
(the public detections SORT was published with are ``frame,-1,x,y,w,h,score,-1,-1,-1``);
track files, which SORT writes, are ``frame,id,x,y,w,h,1,-1,-1,-1`` with two decimals.

The sequence of a detection file is named after its folder: in the MOTChallenge layout
``<seq>/det/det.txt`` that is the folder above ``det/``; in the layout of the published
SORT's ``data/`` folder, ``det/<seq>/det.txt``, it is the folder holding the file. See
:func:`sequence_name`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skyquery.arrays import FloatArray, IntArray
from skyquery.errors import TrackFormatError


@dataclass(frozen=True)
class MotBoxes:
    """The rows of a MOTChallenge file as columns.

    Attributes
    ----------
    frame : ndarray of int, (n,)
        Frame numbers (from 1).
    ids : ndarray of int, (n,)
        Object or track ids; ``-1`` in detection files.
    xywh : ndarray of float, (n, 4)
        Top-left corner and size, pixels.
    score : ndarray of float, (n,)
        Detection confidence (the 7th column; 1 when the file has only six).
    """

    frame: IntArray
    ids: IntArray
    xywh: FloatArray
    score: FloatArray

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def xyxy(self) -> FloatArray:
        """Boxes as ``x1, y1, x2, y2``."""
        out = self.xywh.copy()
        out[:, 2:] += out[:, :2]
        return out


def _bad(path: Path, line: int, what: str) -> TrackFormatError:
    return TrackFormatError(f"{path}:{line}: {what}")


def parse_mot(text: str, path: Path | str = "<text>") -> MotBoxes:
    """Parse MOTChallenge rows from ``text``; errors name ``path`` and the line.

    Raises
    ------
    TrackFormatError
        When a row has fewer than six fields, a field is not a number, a frame number is
        not a whole number >= 1, or a box has a size that is not finite and positive.
    """
    path = Path(path)
    lines = text.splitlines()
    numbers = [i + 1 for i, ln in enumerate(lines) if ln.strip()]
    rows = [lines[i - 1].split(",") for i in numbers]
    short = [(n, r) for n, r in zip(numbers, rows, strict=True) if len(r) < 6]
    if short:
        n, r = short[0]
        raise _bad(path, n, f"expected at least 6 comma-separated fields, got {len(r)}")
    try:
        table = np.array([[*r[:6], r[6] if len(r) > 6 else "1"] for r in rows], dtype=np.float64)
    except ValueError:
        for n, r in zip(numbers, rows, strict=True):
            for k, v in enumerate(r[:7]):
                try:
                    float(v)
                except ValueError:
                    raise _bad(path, n, f"expected a number in field {k + 1}, got {v!r}") from None
        raise  # pragma: no cover - numpy and float() disagree
    table = table.reshape(-1, 7)
    frame = table[:, 0]
    bad = np.flatnonzero(~(np.isfinite(frame) & (frame >= 1) & (frame == np.floor(frame))))
    if len(bad):
        i = int(bad[0])
        raise _bad(path, numbers[i], f"expected a whole frame number >= 1, got {rows[i][0]!r}")
    wh = table[:, 4:6]
    bad = np.flatnonzero(~(np.isfinite(table[:, 1:6]).all(1) & (wh > 0).all(1)))
    if len(bad):
        i = int(bad[0])
        raise _bad(
            path,
            numbers[i],
            f"expected a finite box with positive width and height, got "
            f"x,y,w,h = {','.join(s.strip() for s in rows[i][2:6])}",
        )
    return MotBoxes(
        frame=frame.astype(np.int64),
        ids=table[:, 1].astype(np.int64),
        xywh=table[:, 2:6].copy(),
        score=table[:, 6].copy(),
    )


def read_mot(path: Path | str) -> MotBoxes:
    """Read a MOTChallenge detection or track file.

    Examples
    --------
    >>> dets = read_mot("det.txt")  # doctest: +SKIP
    >>> dets.xyxy[:1]  # doctest: +SKIP
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise TrackFormatError(f"expected a MOTChallenge file, found nothing at {path}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise TrackFormatError(f"expected a readable MOTChallenge text file, {path}: {e}") from e
    return parse_mot(text, path)


def format_mot_tracks(frame: IntArray, ids: IntArray, xyxy: FloatArray) -> str:
    """SORT's track rows ``frame,id,x,y,w,h,1,-1,-1,-1`` (two decimals), one per line."""
    xyxy = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    cols = (
        np.asarray(frame).tolist(),
        np.asarray(ids).tolist(),
        xyxy[:, 0].tolist(),
        xyxy[:, 1].tolist(),
        (xyxy[:, 2] - xyxy[:, 0]).tolist(),
        (xyxy[:, 3] - xyxy[:, 1]).tolist(),
    )
    # %-formatting on purpose: it is how the published SORT writes its rows.
    fmt = "%d,%d,%.2f,%.2f,%.2f,%.2f,1,-1,-1,-1\n"
    return "".join(fmt % row for row in zip(*cols, strict=True))


def write_mot_tracks(path: Path | str, frame: IntArray, ids: IntArray, xyxy: FloatArray) -> None:
    """Write SORT's track rows (see :func:`format_mot_tracks`) to ``path``."""
    Path(path).write_text(format_mot_tracks(frame, ids, xyxy))


def sequence_name(path: Path | str) -> str:
    """The sequence a detection file belongs to, from its folders.

    ``<seq>/det/det.txt`` (MOTChallenge) gives ``<seq>``, the folder above ``det/``;
    any other ``<seq>/<file>`` (such as ``det/<seq>/det.txt``, the published SORT's data
    layout) gives the folder holding the file. A file with no folder is named after its
    stem.

    Examples
    --------
    >>> sequence_name("MOT15/train/TUD-Campus/det/det.txt")
    'TUD-Campus'
    >>> sequence_name("mot15/det/TUD-Campus/det.txt")
    'TUD-Campus'
    """
    p = Path(path)
    parent = p.parent
    if parent.name == "det" and parent.parent.name:
        return parent.parent.name
    if parent.name and parent.name not in (".", ".."):
        return parent.name
    return p.stem
