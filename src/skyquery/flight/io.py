"""The flight directory: what a drone uploads and what the simulator writes.

A flight directory holds::

    flight.json      the :class:`~skyquery.flight.model.Flight` record (``Flight.to_dict``)
    video.mp4        the video, or frames/000000.jpg ... (one image per frame)
    telemetry.csv    t, lon, lat, alt_m, yaw_deg[, extras] -- or the drone's own .SRT / a .gpx
    groundtruth/     simulator only: poses.csv, footprints.csv, objects.csv, world/ (carried
                     as a path; :mod:`skyquery.flight.groundtruth` reads and writes it)

:func:`read_flight_dir` checks the layout and reads flight.json and the
telemetry (:func:`read_flight_meta` reads flight.json alone, as a plain JSON object); it does
not decode the video (:func:`skyquery.flight.video.probe_video` does that, at ingest).
:func:`write_flight_dir` writes a directory atomically: everything goes to a temporary sibling
folder, which is renamed into place.
:func:`staged_dir` is that mechanism on its own, for writers that make a directory's files
themselves (the simulator): the temporary folder is named ``.<name>.partial-<pid>...``
beside the target, and is removed when the writer fails or is interrupted.

A writer may promise files in flight.json: ``extra["files"]`` lists paths relative to the
directory (``["video.mp4", "telemetry.csv", "groundtruth/poses.csv", ...]``). The reader
refuses a directory that lacks any promised file, and any leftover ``.partial-`` folder, so
that a half-written flight is never taken for a complete one.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import secrets
import shutil
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from skyquery.errors import FlightFormatError
from skyquery.flight.model import Flight, Telemetry

#: Video file names a flight directory may use (the first is what we write).
VIDEO_NAMES: tuple[str, ...] = ("video.mp4", "video.mov", "video.avi", "video.mkv")
#: Telemetry file suffixes a flight directory may use besides ``telemetry.csv``.
TELEMETRY_SUFFIXES: tuple[str, ...] = (".csv", ".srt", ".gpx")
FRAMES_DIR = "frames"
GROUNDTRUTH_DIR = "groundtruth"
#: The folder of the world's layers (PNG masks with world files) a simulated flight holds.
LAYERS_DIR = "layers"
FLIGHT_JSON = "flight.json"
TELEMETRY_CSV = "telemetry.csv"
#: The ``flight.json`` ``extra`` key that lists the files a complete directory holds.
FILES_KEY = "files"
#: Marks a folder that a writer has not finished: ``.<name>.partial-<pid>.<random>``.
PARTIAL_TAG = ".partial-"
_PARTIAL_RE = re.compile(r"^\..+\.partial-\d+(\..*)?$")


@dataclass(frozen=True)
class FlightDir:
    """A flight directory that has been read and checked.

    Parameters
    ----------
    root : Path
        The directory.
    flight : Flight
        The content of ``flight.json``.
    telemetry : Telemetry
        The telemetry, as its reader normalised it (times on the telemetry's
        own clock; add ``flight.telemetry_offset_s`` for the video clock).
    telemetry_path : Path
        The telemetry file that was read.
    video_path : Path or None
        The video file, when the flight has one.
    frames_dir : Path or None
        The ``frames/`` folder, when the flight is a folder of images instead.
    groundtruth_dir : Path or None
        ``groundtruth/`` when present (simulated flights).
    """

    root: Path
    flight: Flight
    telemetry: Telemetry
    telemetry_path: Path
    video_path: Path | None
    frames_dir: Path | None
    groundtruth_dir: Path | None

    @property
    def media_path(self) -> Path:
        """The video file or the frames folder, whichever the flight has."""
        media = self.video_path or self.frames_dir
        if media is None:  # only with read_flight_dir(..., require_media=False)
            raise FlightFormatError(
                f"expected a video or frames/ in flight directory {self.root}, found neither"
            )
        return media

    @property
    def media_kind(self) -> str:
        """``"video"``, ``"frames"``, or ``"none"`` (read with ``require_media=False``)."""
        if self.video_path is not None:
            return "video"
        return "frames" if self.frames_dir is not None else "none"


def read_flight_dir(path: str | Path, *, require_media: bool = True) -> FlightDir:
    """Read and check a flight directory.

    Parameters
    ----------
    path : str or Path
        The flight directory.
    require_media : bool
        With ``False``, a directory with neither a video nor ``frames/`` is
        accepted (``video_path`` and ``frames_dir`` are then None). The
        simulator's fast mode writes such directories, marked with
        ``"render": false`` in flight.json's ``extra``.

    Returns
    -------
    FlightDir

    Raises
    ------
    FlightFormatError
        The folder is missing or is a writer's unfinished ``.partial-`` folder, flight.json
        is missing or not a JSON object with the flight fields, a file that flight.json's
        ``extra["files"]`` promises is missing, there is no video and no ``frames/`` (unless
        ``require_media`` is false), or both, or
        there is no telemetry file or more than one.
    TelemetryError
        The telemetry file is malformed (raised by its reader).

    Examples
    --------
    >>> fd = read_flight_dir("flights/f001")               # doctest: +SKIP
    >>> fd.flight.id, len(fd.telemetry), fd.media_kind      # doctest: +SKIP
    ('f001', 300, 'video')
    """
    root = Path(path)
    if is_partial(root):
        raise FlightFormatError(
            f"expected a complete flight directory, got {root}, which an interrupted writer "
            "left unfinished (delete it and write the flight again)"
        )
    if not root.is_dir():
        raise FlightFormatError(f"expected a flight directory at {root}, found none")
    flight = _read_flight_json(root / FLIGHT_JSON)
    _check_promised_files(root, flight)
    video_path, frames_dir = _find_media(root, require_media)
    telemetry_path = _find_telemetry(root)
    telemetry = _read_telemetry(telemetry_path)
    gt = root / GROUNDTRUTH_DIR
    return FlightDir(
        root=root,
        flight=flight,
        telemetry=telemetry,
        telemetry_path=telemetry_path,
        video_path=video_path,
        frames_dir=frames_dir,
        groundtruth_dir=gt if gt.is_dir() else None,
    )


def write_flight_dir(
    path: str | Path,
    flight: Flight,
    telemetry: Telemetry,
    *,
    video_src: str | Path | None = None,
    frames: str | Path | Sequence[str | Path] | None = None,
    groundtruth_src: str | Path | None = None,
    overwrite: bool = False,
) -> Path:
    """Write a flight directory atomically.

    Everything is written into a temporary folder beside ``path``, which is
    then renamed to ``path``: a reader sees either no directory or a complete
    one, never half of it.

    Parameters
    ----------
    path : str or Path
        The directory to create.
    flight : Flight
        Written to ``flight.json``.
    telemetry : Telemetry
        Written to ``telemetry.csv``.
    video_src : path, optional
        A video file, copied to ``video.mp4`` (or ``video<suffix>``).
    frames : path or sequence of paths, optional
        A folder of images, or the image files in frame order, copied to
        ``frames/000000<suffix>`` ...  Give exactly one of ``video_src`` and ``frames``.
    groundtruth_src : path, optional
        A folder copied to ``groundtruth/``.
    overwrite : bool
        Replace an existing directory at ``path`` (else it is an error).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    FlightFormatError
        Both or neither of ``video_src`` and ``frames``, a missing source, no
        images, or ``path`` exists and ``overwrite`` is false.
    """
    dest = Path(path)
    if (video_src is None) == (frames is None):
        raise FlightFormatError(
            f"writing {dest}: expected exactly one of video_src and frames, "
            f"got {'both' if video_src is not None else 'neither'}"
        )
    if dest.exists() and not overwrite:
        raise FlightFormatError(f"expected no file or folder at {dest}, found one")
    frame_files = _frame_files(frames, dest) if frames is not None else []
    if video_src is not None and not Path(video_src).is_file():
        raise FlightFormatError(f"writing {dest}: video {video_src} does not exist")
    if groundtruth_src is not None and not Path(groundtruth_src).is_dir():
        raise FlightFormatError(f"writing {dest}: groundtruth folder {groundtruth_src} not found")

    with staged_dir(dest) as tmp:
        _write_telemetry(telemetry, tmp / TELEMETRY_CSV)
        if video_src is not None:
            src = Path(video_src)
            shutil.copyfile(src, tmp / f"video{src.suffix.lower() or '.mp4'}")
        else:
            (tmp / FRAMES_DIR).mkdir()
            for i, f in enumerate(frame_files):
                shutil.copyfile(f, tmp / FRAMES_DIR / f"{i:06d}{f.suffix.lower()}")
        if groundtruth_src is not None:
            shutil.copytree(groundtruth_src, tmp / GROUNDTRUTH_DIR)
        if FILES_KEY in flight.extra:
            # A copied flight promises what this directory holds, not what its source did.
            files = sorted(f.relative_to(tmp).as_posix() for f in tmp.rglob("*") if f.is_file())
            flight = dataclasses.replace(flight, extra={**flight.extra, FILES_KEY: files})
        write_flight_json(flight, tmp / FLIGHT_JSON)
    return dest


def write_flight_json(flight: Flight, path: str | Path) -> None:
    """Write ``flight`` as ``flight.json`` (sorted keys, two-space indent, final newline)."""
    Path(path).write_text(
        json.dumps(flight.to_dict(), indent=2, sort_keys=True) + "\n", encoding="utf-8"
    )


def is_partial(path: str | Path) -> bool:
    """Whether ``path`` names a writer's unfinished folder (``.<name>.partial-<pid>...``)."""
    return bool(_PARTIAL_RE.match(Path(path).name))


@contextmanager
def staged_dir(dest: str | Path) -> Iterator[Path]:
    """Build a directory under a temporary name beside ``dest``; rename it into place at the end.

    Yields an empty folder ``.<dest name>.partial-<pid>.<random>`` in ``dest``'s parent
    (created with its parents). When the ``with`` body finishes, the folder is renamed to
    ``dest``; an existing ``dest`` is moved aside first and removed only once the new one is
    in place, so a reader sees the old directory or the new one, never a mix. When the body
    raises (``KeyboardInterrupt`` included), the temporary folder is removed, ``dest`` is
    left as it was, and the exception propagates.

    The caller decides whether an existing ``dest`` may be replaced, before entering.

    Examples
    --------
    >>> with staged_dir("flights/f001") as tmp:      # doctest: +SKIP
    ...     (tmp / "flight.json").write_text("{}")
    """
    target = Path(dest)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _new_sibling(target, f"{PARTIAL_TAG}{os.getpid()}")
    try:
        yield tmp
        _replace_dir(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


# ----- reading ------------------------------------------------------------------------


def read_flight_meta(path: str | Path) -> dict[str, Any]:
    """The content of a flight directory's ``flight.json`` as a plain JSON object.

    Unlike :func:`read_flight_dir`, nothing beyond the JSON object is checked: callers that
    need one field (the id, the region) of a simulated flight use this.

    Raises
    ------
    FlightFormatError
        flight.json is missing, not UTF-8 JSON, or not a JSON object.
    """
    return _json_object(Path(path) / FLIGHT_JSON)


def _json_object(p: Path) -> dict[str, Any]:
    if not p.is_file():
        raise FlightFormatError(f"expected {p}, found no such file")
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError as e:
        raise FlightFormatError(f"{p}: expected UTF-8 JSON, found undecodable bytes") from e
    except json.JSONDecodeError as e:
        raise FlightFormatError(
            f"{p}: expected valid JSON, found an error at line {e.lineno} column {e.colno} "
            f"({e.msg})"
        ) from e
    if not isinstance(d, dict):
        raise FlightFormatError(f"{p}: expected a JSON object, found {type(d).__name__}")
    return d


def _read_flight_json(p: Path) -> Flight:
    d = _json_object(p)
    try:
        return Flight.from_dict(d, source=str(p))
    except FlightFormatError:
        raise
    except ValueError as e:  # GeoError / ParamError from the model's own checks
        raise FlightFormatError(f"{p}: {e}") from e


def _check_promised_files(root: Path, flight: Flight) -> None:
    promised = flight.extra.get(FILES_KEY)
    if promised is None:
        return
    if not isinstance(promised, list) or not all(isinstance(f, str) for f in promised):
        raise FlightFormatError(
            f"{root / FLIGHT_JSON}: expected extra.{FILES_KEY} to be a list of file names, "
            f"got {promised!r}"
        )
    missing = [f for f in promised if not (root / f).is_file()]
    if missing:
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        raise FlightFormatError(
            f"expected the files that {root / FLIGHT_JSON} lists, got no {missing[0]}{more} "
            "(an incomplete flight directory: write it again)"
        )


def _find_media(root: Path, required: bool = True) -> tuple[Path | None, Path | None]:
    videos = [root / n for n in VIDEO_NAMES if (root / n).is_file()]
    frames = root / FRAMES_DIR
    has_frames = frames.is_dir()
    if len(videos) > 1:
        names = ", ".join(v.name for v in videos)
        raise FlightFormatError(f"{root}: expected one video file, found {len(videos)} ({names})")
    if videos and has_frames:
        raise FlightFormatError(f"{root}: expected {videos[0].name} or {FRAMES_DIR}/, found both")
    if videos:
        return videos[0], None
    if has_frames:
        return None, frames
    if not required:
        return None, None
    raise FlightFormatError(
        f"{root}: expected a video ({VIDEO_NAMES[0]}) or a {FRAMES_DIR}/ folder, found neither"
    )


def _find_telemetry(root: Path) -> Path:
    found = sorted(
        p
        for p in root.iterdir()
        if p.is_file()
        and p.suffix.lower() in TELEMETRY_SUFFIXES
        and (p.suffix.lower() == ".srt" or p.stem.lower() == "telemetry")
    )
    if not found:
        raise FlightFormatError(
            f"{root}: expected a telemetry file ({TELEMETRY_CSV}, *.SRT or telemetry.gpx), "
            "found none"
        )
    if len(found) > 1:
        names = ", ".join(p.name for p in found)
        raise FlightFormatError(
            f"{root}: expected one telemetry file, found {len(found)} ({names})"
        )
    return found[0]


def _read_telemetry(p: Path) -> Telemetry:
    # Imported here: the readers pull in gpxpy/PIL, which reading flight.json never needs.
    from skyquery.flight.telemetry import read_telemetry

    return read_telemetry(p)


# ----- writing ------------------------------------------------------------------------


def _frame_files(frames: str | Path | Sequence[str | Path], dest: Path) -> list[Path]:
    from skyquery.flight.video import IMAGE_SUFFIXES

    if isinstance(frames, str | Path):
        folder = Path(frames)
        if not folder.is_dir():
            raise FlightFormatError(f"writing {dest}: frames folder {folder} does not exist")
        files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    else:
        files = [Path(f) for f in frames]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise FlightFormatError(f"writing {dest}: frame image {missing[0]} does not exist")
    if not files:
        raise FlightFormatError(f"writing {dest}: expected at least one frame image, found none")
    return files


def _write_telemetry(tel: Telemetry, p: Path) -> None:
    from skyquery.flight.telemetry.csv import write_csv

    write_csv(tel, p)


def _new_sibling(dest: Path, tag: str) -> Path:
    """Create a fresh empty folder ``.<name><tag>.<random>`` beside ``dest``.

    ``os.mkdir`` rather than ``tempfile.mkdtemp``: the folder becomes the result, so it
    takes the user's umask instead of mkdtemp's private mode 0700.
    """
    for _ in range(100):
        cand = dest.parent / f".{dest.name}{tag}.{secrets.token_hex(4)}"
        try:
            cand.mkdir()
        except FileExistsError:
            continue
        return cand
    raise FileExistsError(f"cannot create a temporary folder beside {dest}")  # pragma: no cover


def _replace_dir(tmp: Path, dest: Path) -> None:
    """Rename ``tmp`` to ``dest``; an existing ``dest`` is moved aside first, then removed."""
    if not dest.exists():
        os.replace(tmp, dest)
        return
    old = _new_sibling(dest, f".old-{os.getpid()}")
    os.replace(dest, old / dest.name)
    try:
        os.replace(tmp, dest)
    except BaseException:
        os.replace(old / dest.name, dest)
        raise
    shutil.rmtree(old, ignore_errors=True)
