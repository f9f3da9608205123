"""Ground control points in OpenDroneMap's ``gcp_list.txt`` format: the one reader and writer.

The file, as OpenDroneMap reads it::

    WGS84 UTM 17N
    289370.12 4617630.43 181.20 1532.4 804.1 DJI_0083.JPG gcp1
    289370.12 4617630.43 181.20 402.9 1175.6 DJI_0084.JPG gcp1
    289412.80 4617598.02 181.05 960.0 540.0 video.mp4:1250 chk1

- **Line 1, the CRS** of the coordinates: ODM's ``WGS84 UTM <zone><N|S>`` form, an EPSG code
  (``EPSG:32617``), a PROJ string (``+proj=utm +zone=17 +datum=WGS84 +units=m +no_defs``) or
  anything else pyproj reads (WKT). In a geographic CRS (``EPSG:4326``) ``geo_x`` is the
  longitude and ``geo_y`` the latitude.
- **Then one row per observation:** ``geo_x geo_y geo_z im_x im_y image_name [label
  [extra ...]]``, separated by spaces or tabs. ``im_x``/``im_y`` are full-resolution pixels
  of the image (origin at the top-left corner, x right, y down). The 7th column, when
  present, is the point's label (ODM's ``gcp_name``); rows without one that share their
  coordinates are one point, named ``gcp1``, ``gcp2``, ... in order of appearance. Columns
  after the label are kept as ``extra``. ``#`` starts a comment; blank lines are skipped;
  a UTF-8 byte-order mark is ignored.
- **Image names** are a photo's file name (``DJI_0083.JPG``), a frame file of a flight
  directory (``frames/000123.jpg``: frame 123) or a video frame (``video.mp4:1250``: frame
  1250 of video.mp4, counted from 0).
- **Check points:** a point whose label starts with :data:`CHECK_PREFIX` (``chk``, any
  case) is a check point: aligners leave it out of the solve and report its error.

:func:`read_gcp_list` converts the points to a region's frame (x east, y north, metres;
:class:`skyquery.geo.crs.Region`). A row that does not parse is skipped and reported with
its line number (:attr:`GcpList.skipped`); a missing file, an unreadable CRS line or a file
without one valid row raises :class:`GcpFileError`. :func:`write_gcp_list` writes the same
format back.

Heights (``geo_z``) keep the file's vertical datum; only their unit is converted (a CRS in
US survey feet gives feet in x, y and z, and ``z_m`` is then metres). A flat-ground aligner
uses them relative to each other.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path, PurePosixPath

import numpy as np
from pyproj import CRS, Transformer
from pyproj.aoi import AreaOfInterest
from pyproj.database import query_utm_crs_info
from pyproj.exceptions import CRSError

from skyquery.arrays import FloatArray
from skyquery.errors import GeoError
from skyquery.geo.crs import Region

#: A label starting with this (any case) marks a check point: measured, not used in the solve.
CHECK_PREFIX = "chk"
#: The columns every row must have.
COLUMNS = ("geo_x", "geo_y", "geo_z", "im_x", "im_y", "image_name")

_ODM_UTM = re.compile(r"^WGS84\s+UTM\s+(\d{1,2})\s*([NS])$", re.IGNORECASE)
_VIDEO_FRAME = re.compile(r"^(?P<image>.+):(?P<frame>\d+)$")
#: Folder of a flight directory's frame files (``frames/000123.jpg``).
FRAMES_DIR = "frames"
#: Same point: coordinates within this (metres, region frame).
_SAME_POINT_M = 1e-3


class GcpFileError(GeoError):
    """A gcp_list.txt is missing, has no readable CRS line, or has no valid row."""


@dataclass(frozen=True)
class Gcp:
    """One observation of a ground control point: a surveyed point seen at a pixel.

    Parameters
    ----------
    label : str
        The point's name (the file's 7th column, or ``gcpN`` for an unnamed point).
        Several observations (one per image) share a label.
    x_m, y_m : float
        The point in the region frame (metres east and north of the anchor).
    z_m : float
        Its height in the file's vertical datum, in metres.
    u_px, v_px : float
        Where it is in the image: full-resolution pixels, x right and y down from the
        top-left corner.
    image : str
        The image file: a photo's name, a frame file, or a video file.
    frame : int or None
        The frame of a video (``video.mp4:FRAME``) or of a frame file
        (``frames/000123.jpg``); None for a photo.
    line : int
        The file's line number of the row (1-based; 0 for a point made in memory).
    extra : tuple of str
        Columns after the label.
    """

    label: str
    x_m: float
    y_m: float
    z_m: float
    u_px: float
    v_px: float
    image: str
    frame: int | None = None
    line: int = 0
    extra: tuple[str, ...] = ()

    @property
    def is_check(self) -> bool:
        """Whether this is a check point (label starts with :data:`CHECK_PREFIX`)."""
        return is_check_label(self.label)

    @property
    def image_name(self) -> str:
        """The image column as written in the file (``video.mp4:1250`` for a video frame)."""
        if self.frame is None or _frame_of_file(self.image) is not None:
            return self.image
        return f"{self.image}:{self.frame}"


@dataclass(frozen=True)
class SkippedRow:
    """A row of the file that was not read: its line number and why."""

    line: int
    reason: str

    def __str__(self) -> str:
        return f"line {self.line}: {self.reason}"


@dataclass(frozen=True)
class GcpList:
    """A gcp_list.txt read into a region frame.

    Parameters
    ----------
    crs_text : str
        The CRS line as written (line 1).
    gcps : tuple of Gcp
        Every valid observation, in file order.
    skipped : tuple of SkippedRow
        The rows that were not read, with their line numbers and reasons.
    source : str
        Where it was read from (for messages); empty for a list made in memory.
    region : Region or None
        The frame of ``x_m``/``y_m``; None means the frame of whoever uses the list.

    Examples
    --------
    >>> g = GcpList("EPSG:4326", (Gcp("gcp1", 0.0, 0.0, 180.0, 10.0, 20.0, "a.jpg"),))
    >>> g.labels, len(g.control), len(g.checks)
    (('gcp1',), 1, 0)
    """

    crs_text: str
    gcps: tuple[Gcp, ...]
    skipped: tuple[SkippedRow, ...] = ()
    source: str = ""
    region: Region | None = None

    def __len__(self) -> int:
        return len(self.gcps)

    @cached_property
    def labels(self) -> tuple[str, ...]:
        """The distinct point labels, in order of first appearance."""
        return tuple(dict.fromkeys(g.label for g in self.gcps))

    @property
    def control(self) -> tuple[Gcp, ...]:
        """The observations of control points (used in the solve)."""
        return tuple(g for g in self.gcps if not g.is_check)

    @property
    def checks(self) -> tuple[Gcp, ...]:
        """The observations of check points (held out, measured)."""
        return tuple(g for g in self.gcps if g.is_check)

    def points_m(self) -> dict[str, tuple[float, float, float]]:
        """Each label's surveyed ``(x_m, y_m, z_m)`` in the region frame."""
        return {g.label: (g.x_m, g.y_m, g.z_m) for g in self.gcps}

    def in_region(self, region: Region) -> GcpList:
        """The same points in another region's frame (through WGS84; heights unchanged).

        A list without a region (made in memory) is taken to be in ``region`` already.
        """
        if self.region is None or self.region == region or not self.gcps:
            return GcpList(self.crs_text, self.gcps, self.skipped, self.source, region)
        lon, lat = self.region.to_lonlat([g.x_m for g in self.gcps], [g.y_m for g in self.gcps])
        x, y = region.to_local(lon, lat)
        gcps = tuple(
            Gcp(g.label, float(a), float(b), g.z_m, g.u_px, g.v_px, g.image, g.frame, g.line,
                g.extra)
            for g, a, b in zip(self.gcps, x, y, strict=True)
        )  # fmt: skip
        return GcpList(self.crs_text, gcps, self.skipped, self.source, region)

    def with_checks(self, labels: Iterable[str]) -> GcpList:
        """This list with the points ``labels`` turned into check points (``chk`` + label).

        Used to hold out points of a file that marks none (``align --checkpoints K``).
        """
        want = set(labels)
        unknown = sorted(want - set(self.labels))
        if unknown:
            raise GcpFileError(
                f"expected check point labels among {list(self.labels)}, got {unknown}"
            )
        gcps = tuple(
            _relabel(g, CHECK_PREFIX + g.label) if g.label in want and not g.is_check else g
            for g in self.gcps
        )
        return GcpList(self.crs_text, gcps, self.skipped, self.source, self.region)


def is_check_label(label: str) -> bool:
    """Whether a label marks a check point (it starts with :data:`CHECK_PREFIX`, any case)."""
    return label.lower().startswith(CHECK_PREFIX)


def parse_crs(text: str) -> CRS:
    """The CRS of a gcp_list.txt's first line (ODM's ``WGS84 UTM 17N``, EPSG, PROJ, WKT).

    Examples
    --------
    >>> parse_crs("WGS84 UTM 17N").to_epsg()
    32617
    >>> parse_crs("EPSG:32616").to_epsg()
    32616
    """
    s = text.strip()
    m = _ODM_UTM.match(s)
    if m is not None:
        zone = int(m.group(1))
        if not 1 <= zone <= 60:
            raise GcpFileError(f"expected a UTM zone in 1..60 in the CRS line, got {s!r}")
        return CRS.from_epsg((32600 if m.group(2).upper() == "N" else 32700) + zone)
    try:
        crs = CRS.from_user_input(s)
    except CRSError as e:
        raise GcpFileError(
            "expected a CRS on line 1 (a PROJ string, EPSG:code or 'WGS84 UTM 17N'), "
            f"found {s[:80]!r}"
        ) from e
    if not (crs.is_projected or crs.is_geographic):
        raise GcpFileError(
            f"expected a projected or geographic CRS on line 1, found {crs.name!r} ({s[:80]!r})"
        )
    return crs


def utm_crs_text(lon: float, lat: float) -> str:
    """ODM's name of the WGS84 UTM zone holding ``(lon, lat)``, e.g. ``'WGS84 UTM 17N'``."""
    info = query_utm_crs_info(
        datum_name="WGS 84",
        area_of_interest=AreaOfInterest(lon, lat, lon, lat),
    )
    # The plain zones (EPSG 326zz / 327zz), not the polar or national variants.
    codes = sorted(int(i.code) for i in info if i.auth_name == "EPSG" and _is_wgs84_utm(i.code))
    if not codes:
        raise GeoError(f"expected a point inside a WGS84 UTM zone, got lon {lon}, lat {lat}")
    code = codes[0]
    return f"WGS84 UTM {code % 100}{'N' if code < 32700 else 'S'}"


def parse_image_name(name: str) -> tuple[str, int | None]:
    """``(image, frame)`` of an image column: ``video.mp4:12`` is frame 12 of video.mp4.

    A frame file of a flight directory (``frames/000123.jpg``) is frame 123; a photo's
    name has no frame.

    Examples
    --------
    >>> parse_image_name("video.mp4:1250")
    ('video.mp4', 1250)
    >>> parse_image_name("frames/000123.jpg")
    ('frames/000123.jpg', 123)
    >>> parse_image_name("DJI_0083.JPG")
    ('DJI_0083.JPG', None)
    """
    m = _VIDEO_FRAME.match(name)
    if m is not None:
        return m.group("image"), int(m.group("frame"))
    return name, _frame_of_file(name)


def read_gcp_list(path: str | Path, region: Region) -> GcpList:
    """Read a gcp_list.txt into ``region``'s frame (see the module docstring).

    Raises
    ------
    GcpFileError
        The file is missing or unreadable, line 1 is not a CRS, or no row is valid.
    """
    p = Path(path)
    if p.is_dir():
        raise GcpFileError(f"expected a gcp_list.txt file, found the folder {p}")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError as e:
        raise GcpFileError(f"expected a gcp_list.txt file at {p}, found nothing there") from e
    except (OSError, UnicodeDecodeError) as e:
        raise GcpFileError(f"expected a readable UTF-8 text file at {p}, got {e}") from e
    lines = text.replace("\ufeff", "").splitlines()
    header = lines[0].split("#", 1)[0].strip() if lines else ""
    if not header:
        found = "an empty file" if not text.strip() else "an empty first line"
        raise GcpFileError(
            f"{p}: expected the CRS on line 1 (a PROJ string, EPSG:code or 'WGS84 UTM 17N'), "
            f"found {found}"
        )
    if _looks_like_row(header):
        raise GcpFileError(
            f"{p}: expected the CRS on line 1 (a PROJ string, EPSG:code or 'WGS84 UTM 17N'), "
            f"found a data row {header[:60]!r}"
        )
    try:
        crs = parse_crs(header)
    except GcpFileError as e:
        raise GcpFileError(f"{p}: {e}") from e
    rows, skipped = _parse_rows(lines[1:], first_line=2)
    if not rows:
        why = f"; {skipped[0]}" if skipped else ""
        raise GcpFileError(
            f"{p}: expected at least one row '{' '.join(COLUMNS)}' after the CRS line, "
            f"found none ({len(skipped)} rows skipped{why})"
        )
    gx = np.array([r[1] for r in rows])
    gy = np.array([r[2] for r in rows])
    xy = _to_region(crs, region, gx, gy)
    z_factor = _z_to_m(crs)
    gcps, more_skipped = _assign_labels(rows, xy, z_factor)
    skipped_all = tuple(sorted((*skipped, *more_skipped), key=lambda s: s.line))
    if not gcps:
        raise GcpFileError(
            f"{p}: expected at least one valid row after the CRS line, found none "
            f"({len(skipped_all)} rows skipped; {skipped_all[0]})"
        )
    return GcpList(header, tuple(gcps), skipped_all, str(p), region)


def write_gcp_list(
    path: str | Path, gcps: GcpList | Sequence[Gcp], region: Region, crs_text: str | None = None
) -> Path:
    """Write ``gcps`` (region frame) as a gcp_list.txt in ``crs_text`` (default: the list's).

    Coordinates are converted from the region frame to the CRS; every row carries its
    label, so the file reads back to the same points.
    """
    if isinstance(gcps, GcpList):
        text = crs_text or gcps.crs_text
        items: Sequence[Gcp] = gcps.gcps
    else:
        if crs_text is None:
            raise GcpFileError("expected a CRS text to write a list of Gcp, got None")
        text, items = crs_text, gcps
    crs = parse_crs(text)
    x = np.array([g.x_m for g in items], dtype=np.float64)
    y = np.array([g.y_m for g in items], dtype=np.float64)
    to_crs = Transformer.from_crs(region.crs, crs, always_xy=True)
    gx, gy = to_crs.transform(x, y) if len(items) else (x, y)
    xy_fmt = "{:.9f}" if crs.is_geographic else "{:.4f}"
    z_factor = _z_to_m(crs)
    out = [text.strip()]
    for g, a, b in zip(items, np.atleast_1d(gx), np.atleast_1d(gy), strict=True):
        if any(c.isspace() for c in g.image_name + g.label):
            raise GcpFileError(
                f"expected an image name and label without spaces, got {g.image_name!r} "
                f"and {g.label!r}"
            )
        cols = [
            xy_fmt.format(float(a)),
            xy_fmt.format(float(b)),
            f"{g.z_m / z_factor:.4f}",
            f"{g.u_px:.3f}",
            f"{g.v_px:.3f}",
            g.image_name,
            g.label,
            *g.extra,
        ]
        out.append(" ".join(cols))
    dest = Path(path)
    dest.write_text("\n".join(out) + "\n", encoding="utf-8")
    return dest


# ----- parsing ------------------------------------------------------------------------------

#: A parsed row: line, geo_x, geo_y, geo_z, im_x, im_y, image, frame, label or None, extra.
_Row = tuple[int, float, float, float, float, float, str, int | None, str | None, tuple[str, ...]]


@dataclass
class _Labeller:
    """Names unnamed points by their coordinates (ODM groups rows by coordinates)."""

    taken: set[str]
    by_xyz: dict[tuple[float, float, float], str] = field(default_factory=dict)
    n: int = 0

    def name(self, xyz: tuple[float, float, float]) -> str:
        if xyz in self.by_xyz:
            return self.by_xyz[xyz]
        while True:
            self.n += 1
            label = f"gcp{self.n}"
            if label not in self.taken:
                break
        self.by_xyz[xyz] = label
        self.taken.add(label)
        return label


def _parse_rows(lines: Sequence[str], first_line: int) -> tuple[list[_Row], list[SkippedRow]]:
    rows: list[_Row] = []
    skipped: list[SkippedRow] = []
    for k, raw in enumerate(lines):
        ln = first_line + k
        s = raw.split("#", 1)[0].strip()
        if not s:
            continue
        tok = s.split()
        if len(tok) < len(COLUMNS):
            skipped.append(
                SkippedRow(
                    ln,
                    f"expected {len(COLUMNS)} columns ({' '.join(COLUMNS)}), got {len(tok)}",
                )
            )
            continue
        nums: list[float] = []
        bad = None
        for name, t in zip(COLUMNS[:5], tok[:5], strict=True):
            try:
                v = float(t)
            except ValueError:
                bad = f"expected a number for {name}, got {t!r}"
                break
            if not math.isfinite(v):
                bad = f"expected a finite number for {name}, got {t!r}"
                break
            nums.append(v)
        if bad is None and (nums[3] < 0 or nums[4] < 0):
            bad = f"expected pixel coordinates >= 0, got im_x {tok[3]}, im_y {tok[4]}"
        if bad is not None:
            skipped.append(SkippedRow(ln, bad))
            continue
        image, frame = parse_image_name(tok[5])
        label = tok[6] if len(tok) > 6 else None
        rows.append((ln, *nums, image, frame, label, tuple(tok[7:])))  # type: ignore[arg-type]
    return rows, skipped


def _assign_labels(
    rows: Sequence[_Row], xy: FloatArray, z_factor: float
) -> tuple[list[Gcp], list[SkippedRow]]:
    """Label every row; a label seen before at other coordinates skips the row."""
    lab = _Labeller({r[8] for r in rows if r[8] is not None})
    where: dict[str, tuple[int, float, float, float]] = {}
    gcps: list[Gcp] = []
    skipped: list[SkippedRow] = []
    for r, (x, y) in zip(rows, xy, strict=True):
        ln, _, _, gz, u, v, image, frame, label, extra = r
        z = gz * z_factor
        if label is None:
            # Rows without a label are one point when their coordinates are one.
            label = lab.name((round(x / _SAME_POINT_M), round(y / _SAME_POINT_M), round(z, 3)))
        first = where.setdefault(label, (ln, float(x), float(y), z))
        if max(abs(first[1] - x), abs(first[2] - y), abs(first[3] - z)) > _SAME_POINT_M:
            skipped.append(
                SkippedRow(
                    ln,
                    f"expected point {label!r} at its coordinates of line {first[0]}, "
                    f"got a point {math.hypot(first[1] - x, first[2] - y):.3f} m away",
                )
            )
            continue
        gcps.append(Gcp(label, float(x), float(y), z, u, v, image, frame, ln, extra))
    return gcps, skipped


def _looks_like_row(s: str) -> bool:
    tok = s.split()
    if len(tok) < len(COLUMNS):
        return False
    try:
        [float(t) for t in tok[:5]]
    except ValueError:
        return False
    return True


def _frame_of_file(name: str) -> int | None:
    p = PurePosixPath(name.replace("\\", "/"))
    if p.parent.name == FRAMES_DIR and p.stem.isdigit():
        return int(p.stem)
    return None


def _relabel(g: Gcp, label: str) -> Gcp:
    return Gcp(label, g.x_m, g.y_m, g.z_m, g.u_px, g.v_px, g.image, g.frame, g.line, g.extra)


def _to_region(crs: CRS, region: Region, gx: FloatArray, gy: FloatArray) -> FloatArray:
    t = Transformer.from_crs(crs, region.crs, always_xy=True)
    x, y = t.transform(gx, gy)
    return np.column_stack([np.asarray(x, np.float64), np.asarray(y, np.float64)])


def _z_to_m(crs: CRS) -> float:
    """Metres per unit of a projected CRS's axes (heights share them); 1 for geographic."""
    if crs.is_projected and crs.axis_info:
        return float(crs.axis_info[0].unit_conversion_factor)
    return 1.0


def _is_wgs84_utm(code: str) -> bool:
    c = int(code)
    return 32601 <= c <= 32660 or 32701 <= c <= 32760
