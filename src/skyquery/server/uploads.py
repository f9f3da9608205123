"""Flight uploads: a multipart form streamed to disk under a size limit, then ingested.

The form (``POST /api/flights``, ``docs/api.md``) holds either ``archive`` (a tar of a flight
directory, as ``skyquery simulate`` writes one) or ``video`` + ``telemetry`` with optional
text fields. :func:`receive_form` parses the request body as it arrives
(``python-multipart``'s streaming parser) and writes each file part straight into a hidden
staging folder under ``uploads/``; past the limit it stops reading, removes the folder and
raises a 413, so an oversized upload leaves nothing on disk. :func:`ingest_form` unpacks an
archive (tar's ``data`` filter: no absolute paths, no ``..``, no links out), moves the folder
to its final name and ingests it with the store's own ``prepare_*``/``commit_ingest``; a
failed ingest removes the folder again.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import tarfile
import uuid
import warnings
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from python_multipart.exceptions import MultipartParseError
from python_multipart.multipart import MultipartParser, parse_options_header

from skyquery.errors import FlightFormatError, ParamError, TelemetryWarning
from skyquery.flight.io import FLIGHT_JSON
from skyquery.geo.camera import DEFAULT_FOV_X_DEG
from skyquery.server.errors import PayloadTooLargeError
from skyquery.server.names import NAME_RE, check_name
from skyquery.store.catalog import Catalog
from skyquery.store.ingest import (
    IngestParams,
    IngestResult,
    commit_ingest,
    prepare_flight_dir,
    prepare_video,
)

#: The file fields of the form, and its text fields.
FILE_FIELDS: tuple[str, ...] = ("archive", "video", "telemetry")
TEXT_FIELDS: tuple[str, ...] = (
    "flight_id",
    "drone",
    "fov_x_deg",
    "region",
    "anchor_lon",
    "anchor_lat",
    "start",
)
#: The longest text field, bytes.
MAX_TEXT_BYTES = 4096
#: The most members an archive may hold.
MAX_ARCHIVE_MEMBERS = 100_000

_STAGING_PREFIX = ".upload-"
_SUFFIX_RE = re.compile(r"^\.[A-Za-z0-9]{1,10}$")


@dataclass
class UploadForm:
    """A received form: its staging folder, the files in it, the text fields."""

    folder: Path
    files: dict[str, Path] = field(default_factory=dict)
    fields: dict[str, str] = field(default_factory=dict)


def _file_name(field_name: str, filename: str) -> str:
    """The name a file part is saved under: the client's file name when it is a safe name,
    else the field's name with the file's suffix."""
    base = Path(filename.replace("\\", "/")).name
    if NAME_RE.match(base) and ".." not in base and base != FLIGHT_JSON:
        return base
    suffix = Path(base).suffix
    return field_name + (suffix.lower() if _SUFFIX_RE.match(suffix) else "")


class _FormWriter:
    """python-multipart callbacks that write file parts into ``form.folder``."""

    def __init__(self, form: UploadForm) -> None:
        self.form = form
        self._headers: dict[str, bytes] = {}
        self._hname = b""
        self._hvalue = b""
        self._field: str | None = None
        self._text: bytearray | None = None
        self._fh: Any = None

    def callbacks(self) -> dict[str, Any]:
        return {
            "on_part_begin": self._begin,
            "on_header_field": self._header_field,
            "on_header_value": self._header_value,
            "on_header_end": self._header_end,
            "on_headers_finished": self._headers_finished,
            "on_part_data": self._data,
            "on_part_end": self._end,
        }

    def _begin(self) -> None:
        self._headers, self._hname, self._hvalue = {}, b"", b""

    def _header_field(self, data: bytes, start: int, end: int) -> None:
        self._hname += data[start:end]

    def _header_value(self, data: bytes, start: int, end: int) -> None:
        self._hvalue += data[start:end]

    def _header_end(self) -> None:
        self._headers[self._hname.decode("latin-1").lower()] = self._hvalue
        self._hname, self._hvalue = b"", b""

    def _headers_finished(self) -> None:
        _, opts = parse_options_header(self._headers.get("content-disposition", b""))
        name = opts.get(b"name", b"").decode("utf-8", "replace")
        filename = opts.get(b"filename")
        if name not in FILE_FIELDS + TEXT_FIELDS:
            raise ParamError(
                f"expected form fields among {', '.join(FILE_FIELDS + TEXT_FIELDS)}, got {name!r}"
            )
        if name in self.form.files or name in self.form.fields:
            raise ParamError(f"expected the form field {name!r} once, got it twice")
        self._field = name
        if name in FILE_FIELDS:
            if filename is None:
                raise ParamError(f"expected the form field {name!r} to be a file, got text")
            path = self.form.folder / _file_name(name, filename.decode("utf-8", "replace"))
            if path in self.form.files.values():
                path = self.form.folder / f"{name}{path.suffix}"
            self.form.files[name] = path
            self._fh = path.open("wb")
        else:
            self._text = bytearray()

    def _data(self, data: bytes, start: int, end: int) -> None:
        if self._fh is not None:
            self._fh.write(data[start:end])
        elif self._text is not None:
            self._text += data[start:end]
            if len(self._text) > MAX_TEXT_BYTES:
                raise ParamError(
                    f"expected the form field {self._field!r} under {MAX_TEXT_BYTES} bytes, "
                    "got more"
                )

    def _end(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        if self._text is not None and self._field is not None:
            self.form.fields[self._field] = self._text.decode("utf-8", "replace").strip()
            self._text = None

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def staging_folders(uploads_dir: Path) -> list[Path]:
    """The staging folders of uploads in progress (or interrupted)."""
    return sorted(uploads_dir.glob(f"{_STAGING_PREFIX}*"))


async def receive_form(
    content_type: str | None,
    content_length: str | None,
    stream: AsyncIterator[bytes],
    uploads_dir: Path,
    max_bytes: int,
) -> UploadForm:
    """Stream a multipart body to a new staging folder; 413 past ``max_bytes`` (nothing left)."""
    ctype, opts = parse_options_header(content_type or "")
    boundary = opts.get(b"boundary")
    if ctype != b"multipart/form-data" or not boundary:
        raise ParamError(
            f"expected a multipart/form-data body with a boundary, got {content_type or 'none'!r}"
        )
    if content_length is not None and content_length.isdigit() and int(content_length) > max_bytes:
        raise PayloadTooLargeError(
            f"expected an upload of at most {max_bytes} bytes, got {int(content_length)}"
        )
    uploads_dir.mkdir(parents=True, exist_ok=True)
    form = UploadForm(uploads_dir / f"{_STAGING_PREFIX}{uuid.uuid4().hex}")
    form.folder.mkdir()
    writer = _FormWriter(form)
    try:
        parser = MultipartParser(boundary, writer.callbacks())  # type: ignore[arg-type]
        received = 0
        async for chunk in stream:
            received += len(chunk)
            if received > max_bytes:
                raise PayloadTooLargeError(
                    f"expected an upload of at most {max_bytes} bytes, got more"
                )
            parser.write(chunk)
        parser.finalize()
        writer.close()
    except MultipartParseError as e:
        writer.close()
        shutil.rmtree(form.folder, ignore_errors=True)
        raise ParamError(f"expected a well-formed multipart/form-data body, got: {e}") from None
    except BaseException:
        writer.close()
        shutil.rmtree(form.folder, ignore_errors=True)
        raise
    return form


def _float(fields: dict[str, str], name: str) -> float | None:
    text = fields.get(name, "")
    if not text:
        return None
    try:
        return float(text)
    except ValueError:
        raise ParamError(f"expected a number for the form field {name!r}, got {text!r}") from None


def _unpack(archive: Path, dest: Path, max_bytes: int) -> Path:
    """Unpack a tar of a flight directory into ``dest``; returns the flight directory."""
    try:
        with tarfile.open(archive, mode="r:*") as tar:
            members = tar.getmembers()
            if len(members) > MAX_ARCHIVE_MEMBERS:
                raise ParamError(
                    f"expected an archive of at most {MAX_ARCHIVE_MEMBERS} entries, "
                    f"got {len(members)}"
                )
            size = sum(m.size for m in members)
            if size > max_bytes:
                raise PayloadTooLargeError(
                    f"expected an archive that unpacks to at most {max_bytes} bytes, got {size}"
                )
            tar.extractall(dest, filter="data")
    except tarfile.FilterError as e:
        raise ParamError(f"expected archive members inside the flight folder, got {e}") from None
    except (tarfile.TarError, EOFError, OSError) as e:
        raise ParamError(
            f"expected a tar (or tar.gz) archive of a flight directory, got: {e}"
        ) from None
    if (dest / FLIGHT_JSON).is_file():
        return dest
    subdirs = [p for p in dest.iterdir() if p.is_dir() and (p / FLIGHT_JSON).is_file()]
    if len(subdirs) != 1:
        raise FlightFormatError(
            f"expected an archive with {FLIGHT_JSON} at its top or in one folder, got "
            f"{len(subdirs)} folders with one"
        )
    return subdirs[0]


def ingest_form(
    catalog: Catalog, form: UploadForm, uploads_dir: Path, max_bytes: int
) -> tuple[IngestResult, list[str]]:
    """Ingest a received form; returns the result and any telemetry warnings.

    The staging folder becomes ``uploads/u-<id>/`` (the stored flight points into it); it is
    removed when ingest fails or the flight was stored already.
    """
    files, fields = form.files, form.fields
    final = uploads_dir / f"u-{form.folder.name[len(_STAGING_PREFIX) :][:16]}"
    try:
        if "archive" in files:
            if "video" in files or "telemetry" in files or fields:
                raise ParamError("expected an archive alone or video + telemetry, got both")
            os.rename(form.folder, final)
            archive = final / files["archive"].name
            root = _unpack(archive, final / "flight", max_bytes)
            archive.unlink()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", TelemetryWarning)
                prepared = prepare_flight_dir(root, IngestParams())
        else:
            missing = [f for f in ("video", "telemetry") if f not in files]
            if missing:
                raise ParamError(
                    "expected an 'archive' file or both 'video' and 'telemetry', "
                    f"got no {missing[0]!r}"
                )
            lon, lat = _float(fields, "anchor_lon"), _float(fields, "anchor_lat")
            if (lon is None) != (lat is None):
                raise ParamError("expected both anchor_lon and anchor_lat or neither, got one")
            fov = _float(fields, "fov_x_deg")
            fid = fields.get("flight_id") or None
            region = fields.get("region") or None
            if fid is not None:
                check_name(fid, "flight")
            if region is not None:
                check_name(region, "region")
            os.rename(form.folder, final)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", TelemetryWarning)
                prepared = prepare_video(
                    final / files["video"].name,
                    final / files["telemetry"].name,
                    flight_id=fid,
                    drone=fields.get("drone", ""),
                    fov_x_deg=DEFAULT_FOV_X_DEG if fov is None else fov,
                    region_name=region,
                    anchor_lonlat=None if lon is None or lat is None else (lon, lat),
                    start=fields.get("start") or None,
                )
        check_name(prepared.flight.id, "flight")
        result = commit_ingest(catalog, prepared)
    except BaseException:
        shutil.rmtree(form.folder, ignore_errors=True)
        shutil.rmtree(final, ignore_errors=True)
        raise
    if result.status == "already stored":
        with contextlib.suppress(OSError):
            shutil.rmtree(final)
    return result, [str(w.message) for w in caught if issubclass(w.category, TelemetryWarning)]
