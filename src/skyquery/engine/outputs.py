"""Writing a run's dataframes to an output folder, all at once or not at all.

``skyquery run`` writes each named dataframe in the formats asked for
(:data:`OUTPUT_FORMATS`; Parquet alone by default, since GeoJSON and CSV of a long fleet
run are ten times its size). The files of one run appear together: they are written into a
staging folder inside ``out``, then moved into place, and only then is the engine state
committed (the ``commit`` callback); a failure at any step moves the previous files back,
so the folder and the state are both the old ones or both the new ones.

The folder keeps a manifest (:data:`MANIFEST`) of the files SkyQuery wrote there. A run
replaces those (and removes the ones it no longer writes), and never overwrites a file it
did not write: :func:`check_out_dir` refuses such a folder before any work is done.

A run killed outright (SIGKILL, a power cut) cannot clean up after itself; the next run
into the same folder first puts it right (:func:`recover_interrupted`): if the killed run
had not yet put its manifest in place, the previous run's files come back from the backup;
either way the staging and backup folders go. Two runs into one folder at the same time
are not supported.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import pyarrow.parquet as pq

from skyquery.engine.dataframes import Frame, Sequences
from skyquery.errors import ParamError, StoreError
from skyquery.geo.crs import Region

#: The formats ``run`` can write; Parquet is the default.
OUTPUT_FORMATS: tuple[str, ...] = ("parquet", "geojson", "csv")
DEFAULT_FORMATS: tuple[str, ...] = ("parquet",)

#: The file in an output folder that lists what SkyQuery wrote there.
MANIFEST = ".skyquery-run.json"

_STAGING_PREFIX = ".skyquery-staging-"
_BACKUP_PREFIX = ".skyquery-previous-"


def parse_formats(text: str) -> tuple[str, ...]:
    """``"parquet,geojson"`` as a tuple of known formats, in the order given.

    Examples
    --------
    >>> parse_formats("geojson, parquet")
    ('geojson', 'parquet')
    """
    names = [t.strip().lower() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in OUTPUT_FORMATS]
    if bad or not names:
        raise ParamError(
            f"expected --format as a comma-separated list of {', '.join(OUTPUT_FORMATS)}, "
            f"got {text!r}"
        )
    return tuple(dict.fromkeys(names))


def output_files(kinds: Mapping[str, type], formats: Iterable[str]) -> list[str]:
    """The file names a run writes for dataframes ``{name: frame type}`` in ``formats``."""
    fmts = tuple(formats)
    out: list[str] = []
    for name, kind in kinds.items():
        if "parquet" in fmts:
            out.append(f"{name}.parquet")
            if kind is Sequences:
                out.append(f"{name}.detections.parquet")
        if "geojson" in fmts:
            out.append(f"{name}.geojson")
        if "csv" in fmts:
            out.append(f"{name}.csv")
    return out


def _written_before(out: Path) -> set[str]:
    """The files the manifest of ``out`` lists (none when there is no manifest)."""
    return _listed(out / MANIFEST)


def _listed(manifest: Path) -> set[str]:
    """The plain file names a manifest lists (none when it is missing or unreadable)."""
    try:
        data = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return set()
    files = data.get("files", []) if isinstance(data, dict) else []
    return {f for f in files if isinstance(f, str) and "/" not in f and f not in ("", ".", "..")}


def recover_interrupted(out: Path) -> None:
    """Put right what a killed :func:`write_outputs` left in ``out`` (see the module notes).

    A run moves the previous files (its manifest first) to a backup folder, moves the new
    ones in (its manifest last), commits, then removes the staging and backup folders.
    Killed before its manifest was in place, the folder has no manifest: the files it had
    moved in go, and the backup's come back. Killed later, its files are complete and stay.
    """
    if not out.is_dir():
        return
    stagings = sorted(out.glob(f"{_STAGING_PREFIX}*"))
    backups = sorted(out.glob(f"{_BACKUP_PREFIX}*"))
    if not stagings and not backups:
        return
    restore = not (out / MANIFEST).exists()
    for staging in stagings:
        if restore:
            for name in _listed(staging / MANIFEST):
                # Moved in from staging before the kill (a user's file of that name was
                # refused by check_out_dir before that run began).
                if not (staging / name).exists() and (out / name).is_file():
                    (out / name).unlink()
        shutil.rmtree(staging, ignore_errors=True)
    for backup in backups:
        if restore:
            for old in sorted(backup.iterdir()):
                if old.is_file():
                    os.replace(old, out / old.name)
        shutil.rmtree(backup, ignore_errors=True)


def check_out_dir(out: Path, files: Iterable[str]) -> None:
    """Refuse an output folder that a run cannot write ``files`` into without harm.

    What a killed earlier run left there is put right first (:func:`recover_interrupted`).

    Raises
    ------
    ParamError
        ``out`` is an existing file, lies under a file, or holds one of ``files`` that
        SkyQuery did not write (not in its manifest).
    """
    if out.exists() and not out.is_dir():
        raise ParamError(f"expected --out to name a folder, got the existing file {out}")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ParamError(
                    f"expected --out under a folder, got {out} under the file {parent}"
                )
            break
    if not out.is_dir():
        return
    recover_interrupted(out)
    ours = _written_before(out)
    theirs = [f for f in files if (out / f).exists() and f not in ours]
    if theirs:
        raise ParamError(
            f"expected --out {out} to hold no files but SkyQuery's, got {theirs[0]} "
            "that an earlier run did not write (choose another --out)"
        )


def write_frame(frame: Frame, name: str, fmt: str, folder: Path, region: Region) -> None:
    """Write one dataframe in one format into ``folder`` (see :func:`output_files`)."""
    if fmt == "parquet":
        pq.write_table(frame.to_arrow(), folder / f"{name}.parquet")
        if isinstance(frame, Sequences):
            pq.write_table(frame.detection_table(), folder / f"{name}.detections.parquet")
    elif fmt == "geojson":
        text = json.dumps(frame.to_geojson(region), allow_nan=False)
        (folder / f"{name}.geojson").write_text(text + "\n", encoding="utf-8")
    elif fmt == "csv":
        frame.to_csv(folder / f"{name}.csv")
    else:
        raise ParamError(f"expected an output format in {OUTPUT_FORMATS}, got {fmt!r}")


def write_outputs(
    frames: Mapping[str, Frame],
    out: Path,
    region: Region,
    formats: Iterable[str] = DEFAULT_FORMATS,
    *,
    commit: Callable[[], None] | None = None,
) -> list[str]:
    """Write every dataframe into ``out`` in ``formats``, then call ``commit``.

    Either every new file is in place and ``commit`` returned, or (on any exception,
    Ctrl-C included) ``out`` is as it was and the exception propagates (an ``OSError``,
    such as a full disk, as a :class:`~skyquery.errors.StoreError`).

    Returns
    -------
    list of str
        The file names written.
    """
    fmts = tuple(formats)
    kinds = {n: type(f) for n, f in frames.items()}
    files = output_files(kinds, fmts)
    check_out_dir(out, files)
    made = _missing_dirs(out)
    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=_STAGING_PREFIX, dir=out))
    backup = staging.with_name(staging.name.replace(_STAGING_PREFIX, _BACKUP_PREFIX))
    moved_in: list[str] = []
    moved_out: list[str] = []
    try:
        for name, frame in frames.items():
            for fmt in fmts:
                write_frame(frame, name, fmt, staging, region)
        manifest = {"files": files}
        (staging / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
        backup.mkdir()
        # The previous run's files leave (to the backup) before the new ones arrive.
        for f in sorted(_written_before(out) | {MANIFEST}):
            if (out / f).is_file():
                os.replace(out / f, backup / f)
                moved_out.append(f)
        for f in [*files, MANIFEST]:
            os.replace(staging / f, out / f)
            moved_in.append(f)
        if commit is not None:
            commit()
    except BaseException as e:
        for f in moved_in:
            (out / f).unlink(missing_ok=True)
        for f in moved_out:
            os.replace(backup / f, out / f)
        shutil.rmtree(staging, ignore_errors=True)
        shutil.rmtree(backup, ignore_errors=True)
        for d in made:
            _remove_if_empty(d)
        if isinstance(e, OSError):
            # A full disk or a permission: the user's to fix, and nothing was changed.
            raise StoreError(
                f"expected to write the outputs into {out}, got: {e}; nothing was changed"
            ) from e
        raise
    shutil.rmtree(staging, ignore_errors=True)
    shutil.rmtree(backup, ignore_errors=True)
    return files


def _missing_dirs(out: Path) -> list[Path]:
    """``out`` and its missing parents, innermost first (what ``mkdir(parents=True)`` makes)."""
    made = []
    p = out
    while not p.exists():
        made.append(p)
        if p.parent == p:
            break
        p = p.parent
    return made


def _remove_if_empty(d: Path) -> None:
    with contextlib.suppress(OSError):
        d.rmdir()


def describe(frames: Mapping[str, Frame]) -> list[str]:
    """One ``name<TAB>type<TAB>rows`` line per dataframe (what ``run`` prints)."""
    return [f"{n}\t{type(f).__name__}\t{len(f)}" for n, f in frames.items()]
