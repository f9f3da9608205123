"""Real parking occupancy: the loader of the German car-park data and its columnar series.

The data (``parking/germany_2021``, see ``docs/parking.md``) are daily wide CSV files
``timestamp,<place_id>,...`` of *free* spaces per car park, and ``meta-data.csv`` with
each park's capacity (``num_all``). An empty cell means "unchanged since the last
reading" (or "not recorded"), so values are forward-filled; the set of columns differs
between days, so days are joined by place id.

:func:`load_occupancy` turns the files into an :class:`OccupancySeries`: occupancy
(capacity minus free spaces, clipped to ``[0, capacity]``) of every place on a regular
time axis, with the feeds' short reporting glitches removed (:func:`remove_glitches`).
:class:`~skyquery.experiments.scheduling.parking_city.ParkingCity` lays the real series out
on the simulated city's grid, so that a simulation loop can ask for the true value of any
cell at any time in O(1).
"""

from __future__ import annotations

import csv
import hashlib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from zoneinfo import ZoneInfo

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from skyquery.arrays import BoolArray, FloatArray, IntArray
from skyquery.arrays import Float32Array as F32Array
from skyquery.errors import ParamError, ParkingDataError

#: Default step of the regular time axis: the data's night-time sampling interval.
DEFAULT_STEP_S = 900.0
#: The local time zone of the German car parks (time-of-day profiles use local time).
LOCAL_TZ = "Europe/Berlin"
_CACHE_VERSION = 2
#: A glitch lasts at most this many samples (30 min at the default step).
GLITCH_MAX_RUN = 2
#: A short excursion larger than this fraction of the capacity is a glitch.
GLITCH_JUMP_FRAC = 0.5
#: ... and one to exactly full or exactly empty already from this fraction (the feeds'
#: failure mode: no free space, or every space free, reported for a moment).
GLITCH_FULL_JUMP_FRAC = 0.2


@dataclass(frozen=True)
class OccupancySeries:
    """Occupancy of car parks on a regular time axis (columnar).

    Parameters
    ----------
    place_ids : array of str, shape (n,)
        Upstream place ids, sorted.
    capacity : array of int, shape (n,)
        Spaces per place (``num_all``, or the most free spaces ever seen where the
        metadata gives none; see ``capacity_known``).
    capacity_known : array of bool, shape (n,)
        True where the capacity comes from ``meta-data.csv``.
    t0_s : float
        Time of the first sample, seconds since the Unix epoch (UTC).
    step_s : float
        Sampling step in seconds; sample ``k`` is at ``t0_s + k * step_s``.
    occupancy : array of float32, shape (n, n_times)
        Parked cars, forward-filled, clipped to ``[0, capacity]`` and cleaned of glitches
        (:func:`remove_glitches`); NaN before a place's first reading.

    Examples
    --------
    >>> s = OccupancySeries(np.array(["a"]), np.array([10]), np.array([True]), 0.0, 60.0,
    ...                     np.array([[np.nan, 3.0, 5.0]], dtype=np.float32))
    >>> s.coverage.tolist(), s.arrivals().tolist()
    ([0.6666666666666666], [[0.0, 0.0, 2.0]])
    """

    place_ids: npt.NDArray[np.str_]
    capacity: IntArray
    capacity_known: BoolArray
    t0_s: float
    step_s: float
    occupancy: F32Array

    def __post_init__(self) -> None:
        n = len(self.place_ids)
        if self.occupancy.ndim != 2 or self.occupancy.shape[0] != n:
            raise ParamError(
                f"occupancy must have shape ({n}, n_times), got {self.occupancy.shape}"
            )
        for name in ("capacity", "capacity_known"):
            if len(getattr(self, name)) != n:
                raise ParamError(f"{name} must have {n} values, got {len(getattr(self, name))}")
        if not self.step_s > 0:
            raise ParamError(f"step_s must be > 0, got {self.step_s!r}")

    def __len__(self) -> int:
        return len(self.place_ids)

    @property
    def n_times(self) -> int:
        """Number of samples on the time axis."""
        return int(self.occupancy.shape[1])

    @property
    def times_s(self) -> FloatArray:
        """Sample times, seconds since the Unix epoch (UTC)."""
        return self.t0_s + self.step_s * np.arange(self.n_times, dtype=np.float64)

    @property
    def coverage(self) -> FloatArray:
        """Fraction of the time axis at which each place has a (forward-filled) value."""
        if self.n_times == 0:
            return np.zeros(len(self))
        return np.asarray(np.isfinite(self.occupancy).mean(axis=1), dtype=np.float64)

    def index_at(self, t_s: npt.ArrayLike) -> IntArray:
        """Sample index in effect at time ``t_s`` (the last sample at or before it), clipped."""
        k = np.floor((np.asarray(t_s, dtype=np.float64) - self.t0_s) / self.step_s)
        return np.clip(k, 0, self.n_times - 1).astype(np.int64)

    def __getitem__(self, index: npt.ArrayLike) -> OccupancySeries:
        """Select places by a boolean mask or an index array."""
        idx = np.asarray(index)
        return OccupancySeries(
            self.place_ids[idx],
            self.capacity[idx],
            self.capacity_known[idx],
            self.t0_s,
            self.step_s,
            self.occupancy[idx],
        )

    def window(self, start_s: float, end_s: float) -> OccupancySeries:
        """The samples with ``start_s <= t < end_s``."""
        t = self.times_s
        keep = (t >= start_s) & (t < end_s)
        first = int(np.argmax(keep)) if keep.any() else 0
        return OccupancySeries(
            self.place_ids,
            self.capacity,
            self.capacity_known,
            float(t[first]) if keep.any() else float(start_s),
            self.step_s,
            np.ascontiguousarray(self.occupancy[:, keep]),
        )

    def arrivals(self) -> F32Array:
        """New cars per sample, estimated as the positive increments of occupancy.

        Counts alone cannot show a car that leaves while another arrives within one
        step, so this is a **lower bound** on the true arrivals (see docs/parking.md).
        The first sample and steps next to an unknown value count 0.
        """
        occ = self.occupancy
        inc = np.zeros_like(occ)
        if occ.shape[1] > 1:
            d = np.diff(occ, axis=1)
            inc[:, 1:] = np.where(np.isfinite(d), np.maximum(d, 0.0), 0.0)
        return inc

    def profile_groups(self, tz: str = LOCAL_TZ) -> tuple[IntArray, int]:
        """Group of each sample: (weekend?, local time-of-day slot); and the group count."""
        zone = ZoneInfo(tz)
        t = self.times_s
        # One offset per sample: a loop over samples (thousands), not over data rows.
        offset = (
            np.array(
                [
                    datetime.fromtimestamp(float(x), UTC)
                    .astimezone(zone)
                    .utcoffset()
                    .total_seconds()  # type: ignore[union-attr]
                    for x in t
                ]
            )
            if len(t)
            else np.zeros(0)
        )
        local = t + offset
        slots = max(1, round(86400.0 / self.step_s))
        slot = (np.mod(local, 86400.0) // self.step_s).astype(np.int64) % slots
        weekday = (np.floor(local / 86400.0).astype(np.int64) + 3) % 7  # 1970-01-01: Thursday
        weekend = (weekday >= 5).astype(np.int64)
        return weekend * slots + slot, 2 * slots

    def profile(self, tz: str = LOCAL_TZ) -> tuple[F32Array, IntArray]:
        """Mean occupancy per (weekday/weekend, local time of day), and each sample's group.

        Returns ``(mean, group)``: ``mean`` has shape (n, n_groups) (NaN where a place
        has no value in a group) and ``group`` the group of each sample.
        """
        group, n_groups = self.profile_groups(tz)
        occ = self.occupancy.astype(np.float64)
        ok = np.isfinite(occ)
        onehot = np.zeros((self.n_times, n_groups))
        onehot[np.arange(self.n_times), group] = 1.0
        sums = np.where(ok, occ, 0.0) @ onehot
        counts = ok.astype(np.float64) @ onehot
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(counts > 0, sums / counts, np.nan)
        return mean.astype(np.float32), group

    def residual_std(self, tz: str = LOCAL_TZ) -> FloatArray:
        """Day-to-day unpredictability of each place, as a fraction of its capacity.

        The standard deviation of occupancy / capacity after subtracting the mean at the
        same local time of day on the same kind of day (weekday or weekend). Small:
        the place repeats its pattern every day; large: it does not.
        """
        mean, group = self.profile(tz)
        resid = (self.occupancy - mean[:, group]) / np.maximum(self.capacity, 1)[:, None]
        ok = np.isfinite(resid)
        n = ok.sum(axis=1)
        sq = np.where(ok, resid.astype(np.float64) ** 2, 0.0).sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.asarray(np.where(n > 0, np.sqrt(sq / np.maximum(n, 1)), np.nan))


def _day_files(root: Path) -> list[Path]:
    files = sorted(root.glob("csv_*/*.csv"), key=lambda p: p.name)
    if not files:
        raise ParkingDataError(f"expected daily CSV files under {root}/csv_*/, found none")
    return files


def read_meta(path: str | Path) -> dict[str, tuple[int | None, float | None, float | None]]:
    """``meta-data.csv``: place id → (capacity ``num_all`` or None, latitude, longitude)."""
    p = Path(path)
    try:
        fh = p.open(newline="", encoding="utf-8")
    except FileNotFoundError:
        raise ParkingDataError(f"expected the metadata file {p}, found nothing") from None
    out: dict[str, tuple[int | None, float | None, float | None]] = {}
    with fh:
        reader = csv.DictReader(fh)
        need = {"place_id", "num_all"}
        if reader.fieldnames is None or not need <= set(reader.fieldnames):
            raise ParkingDataError(
                f"expected columns place_id and num_all in {p}, got {reader.fieldnames}"
            )
        for line, row in enumerate(reader, start=2):
            cap = _opt_number(row.get("num_all"), p, line, "num_all")
            if cap is not None and (cap < 0 or cap != int(cap)):
                raise ParkingDataError(
                    f"{p}: expected a whole num_all >= 0 for {row['place_id']!r}, got {cap:g}"
                )
            out[row["place_id"]] = (
                None if cap is None else int(cap),
                _opt_number(row.get("latitude"), p, line, "latitude"),
                _opt_number(row.get("longitude"), p, line, "longitude"),
            )
    return out


def _opt_number(text: str | None, path: Path, line: int, what: str) -> float | None:
    if text is None or not text.strip():
        return None
    try:
        v = float(text)
    except ValueError:
        raise ParkingDataError(
            f"{path}: expected a number for {what} in record {line}, got {text!r}"
        ) from None
    return v if math.isfinite(v) else None


def _read_day(path: Path) -> tuple[npt.NDArray[np.int64], list[str], F32Array]:
    """One daily file: UTC seconds per row, its place ids, free spaces (NaN = empty)."""
    try:
        with path.open(encoding="utf-8") as fh:
            header = next(csv.reader([fh.readline()]), [])
    except UnicodeDecodeError:
        raise ParkingDataError(f"expected a text CSV in {path}, got binary data") from None
    if not header or header[0] != "timestamp":
        raise ParkingDataError(
            f"expected 'timestamp' as the first column of {path}, got {header[:1]}"
        )
    # Declaring the types skips pyarrow's type inference, which is most of the time.
    types = {name: pa.float32() for name in header[1:]}
    types["timestamp"] = pa.string()
    try:
        table = pacsv.read_csv(path, convert_options=pacsv.ConvertOptions(column_types=types))
    except pa.ArrowInvalid as e:
        raise ParkingDataError(_csv_message(path, header, str(e))) from None
    try:
        ts = pc.cast(
            pc.strptime(table.column(0), format="%Y-%m-%dT%H:%M:%S%z", unit="s"),
            pa.int64(),
        ).to_numpy()
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as e:
        raise ParkingDataError(
            f"expected ISO timestamps like 2021-03-01T00:00:01+00:00 in {path}, got: {e}"
        ) from None
    values = np.full((len(header) - 1, table.num_rows), np.nan, dtype=np.float32)
    for i in range(1, table.num_columns):  # one iteration per column of the day
        values[i - 1] = table.column(i).to_numpy(zero_copy_only=False)
    return np.asarray(ts, dtype=np.int64), header[1:], values


def _csv_message(path: Path, header: list[str], error: str) -> str:
    """pyarrow's conversion error, said with the column's place id and the bad value."""
    col = re.search(r"column #(\d+)", error)
    val = re.search(r"invalid value '([^']*)'", error)
    if col and val and int(col.group(1)) < len(header):
        name = header[int(col.group(1))]
        return f"expected free-space counts in column {name!r} of {path}, got {val.group(1)!r}"
    return f"expected a CSV of free-space counts in {path}, got: {error}"


def remove_glitches(
    occupancy: npt.ArrayLike,
    capacity: npt.ArrayLike,
    *,
    max_run: int = GLITCH_MAX_RUN,
    jump_frac: float = GLITCH_JUMP_FRAC,
    full_jump_frac: float = GLITCH_FULL_JUMP_FRAC,
) -> tuple[F32Array, int]:
    """Replace the short reporting glitches of occupancy series by the reading before them.

    A glitch is a run of at most ``max_run`` samples that leaves *both* of its neighbours
    in the same direction by more than ``jump_frac`` of the capacity, or by more than
    ``full_jump_frac`` of it when every sample of the run reads exactly full or exactly
    empty, and then comes back. No lot gains half its capacity and loses it again within
    half an hour; a feed that reports "no space free" for one reading does. In the German
    data the excursions of one sample thin out smoothly up to 0.3 of the capacity
    (642 between 0.1 and 0.2, 107 between 0.2 and 0.3, 21 between 0.3 and 0.5) and then
    rise again (109 above 0.5, 70 of them at exactly full): on 3 March 2021 at 12:45 UTC
    every Braunschweig garage read full for one sample (the Schloss garage: 352, 1250,
    351 cars). Left in, a glitch becomes a lot's running maximum and a burst of arrivals
    that never happened. A run is replaced by the sample before it, as if the glitch had
    not been read (the loader's forward fill).

    Parameters
    ----------
    occupancy : array, shape (n, n_times)
        Parked cars per place; NaN (unknown) never takes part in a glitch.
    capacity : array, shape (n,)
        Spaces per place.
    max_run, jump_frac, full_jump_frac
        The glitch's longest run (samples) and its smallest jumps (fractions of capacity).

    Returns
    -------
    (cleaned occupancy as float32, number of samples replaced)

    Examples
    --------
    >>> occ, n = remove_glitches([[10, 10, 100, 10, 70, 70, 10]], [100])
    >>> occ.tolist(), n
    ([[10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0]], 3)
    """
    occ = np.array(occupancy, dtype=np.float32, copy=True)
    cap = np.asarray(capacity, dtype=np.float64).reshape(-1, 1)
    if occ.ndim != 2 or cap.shape[0] != occ.shape[0]:
        raise ParamError(
            f"expected occupancy of shape (places, times) and one capacity per place, "
            f"got {occ.shape} and {cap.shape[0]} capacities"
        )
    if not (isinstance(max_run, int) and max_run >= 1):
        raise ParamError(f"max_run must be an int >= 1, got {max_run!r}")
    if not (0 < full_jump_frac <= jump_frac):
        raise ParamError(
            f"expected 0 < full_jump_frac <= jump_frac, got {full_jump_frac!r}, {jump_frac!r}"
        )
    n_times = occ.shape[1]
    fixed = 0
    for run in range(1, max_run + 1):
        while n_times >= run + 2:
            glitch = _glitches(occ, cap, run, jump_frac, full_jump_frac)
            # A glitch beside another (the valley between two spikes looks like one) waits
            # for the next pass, which sees its neighbour fixed.
            glitch[:, 1:] &= ~glitch[:, :-1]
            rows, starts = np.nonzero(glitch)
            if len(rows) == 0:
                break
            for r in range(run):
                occ[rows, starts + 1 + r] = occ[rows, starts]
            fixed += run * len(rows)
    return occ, fixed


def _glitches(
    occ: F32Array, cap: FloatArray, run: int, jump_frac: float, full_jump_frac: float
) -> BoolArray:
    """``[i, k]``: samples ``k + 1 .. k + run`` of place ``i`` are a glitch (see above)."""
    m = occ.shape[1] - run - 1  # runs starting at samples 1 .. m
    left, right = occ[:, :m].astype(np.float64), occ[:, run + 1 :].astype(np.float64)
    parts = [occ[:, 1 + r : 1 + r + m].astype(np.float64) for r in range(run)]
    lo, hi = np.minimum.reduce(parts), np.maximum.reduce(parts)
    full = lo >= cap - 0.5
    empty = hi <= 0.5
    with np.errstate(invalid="ignore"):
        up = lo - np.maximum(left, right)
        down = np.minimum(left, right) - hi
        glitch: BoolArray = (up > np.where(full, full_jump_frac, jump_frac) * cap) | (
            down > np.where(empty, full_jump_frac, jump_frac) * cap
        )
    return glitch


def _cache_key(files: Sequence[Path], meta: Path, step_s: float) -> str:
    h = hashlib.sha256(f"v{_CACHE_VERSION} step={step_s!r}".encode())
    for f in [*files, meta]:
        st = f.stat()
        h.update(f"{f.name}:{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()[:16]


def load_occupancy(
    root: str | Path,
    step_s: float = DEFAULT_STEP_S,
    *,
    cache_dir: str | Path | None = None,
) -> OccupancySeries:
    """Load the daily free-space CSVs under ``root`` as occupancy on a regular time axis.

    Parameters
    ----------
    root : path
        The ``germany_2021`` folder: ``csv_*/YYYY-MM-DD.csv`` and ``meta-data.csv``.
    step_s : float
        Step of the time axis; sample ``k`` holds the value last read at or before
        ``t0 + k * step_s``, where ``t0`` is midnight UTC of the first day.
    cache_dir : path, optional
        Where to keep a compact ``.npz`` of the result, keyed by the file list, sizes
        and modification times; later loads of the same files read it instead.

    Returns
    -------
    OccupancySeries
        Every place that appears in a daily file and has a capacity (from the
        metadata, or else the most free spaces it ever reported, if > 0).

    Raises
    ------
    ParkingDataError
        Missing files, unreadable CSVs, non-numeric counts or bad metadata.
    """
    if not (isinstance(step_s, int | float) and math.isfinite(step_s) and step_s > 0):
        raise ParamError(f"step_s must be a finite number > 0, got {step_s!r}")
    root = Path(root)
    if not root.is_dir():
        raise ParkingDataError(f"expected a parking data folder at {root}, found nothing")
    files = _day_files(root)
    meta_path = root / "meta-data.csv"
    meta = read_meta(meta_path)
    cache = None
    if cache_dir is not None:
        cache = Path(cache_dir) / f"parking_{_cache_key(files, meta_path, step_s)}.npz"
        if cache.is_file():
            with np.load(cache, allow_pickle=False) as z:
                return OccupancySeries(
                    z["place_ids"],
                    z["capacity"],
                    z["capacity_known"],
                    float(z["t0_s"]),
                    float(z["step_s"]),
                    z["occupancy"],
                )

    days = [_read_day(f) for f in files]
    ids = sorted({name for _, names, _ in days for name in names})
    pos = {name: i for i, name in enumerate(ids)}
    t = np.concatenate([ts for ts, _, _ in days])
    free = np.full((len(ids), len(t)), np.nan, dtype=np.float32)
    offset = 0
    for ts, names, vals in days:  # one iteration per day file
        rows = np.fromiter((pos[n] for n in names), dtype=np.int64, count=len(names))
        free[rows, offset : offset + len(ts)] = vals
        offset += len(ts)
    order = np.argsort(t, kind="stable")
    t, free = t[order], free[:, order]

    # Forward-fill: the index of the last reading at or before each row.
    seen = np.isfinite(free)
    last = np.where(seen, np.arange(len(t))[None, :], -1)
    np.maximum.accumulate(last, axis=1, out=last)

    day0 = datetime.strptime(files[0].stem, "%Y-%m-%d").replace(tzinfo=UTC)
    day1 = datetime.strptime(files[-1].stem, "%Y-%m-%d").replace(tzinfo=UTC)
    t0 = day0.timestamp()
    n_times = round((day1.timestamp() + 86400.0 - t0) / step_s)
    grid_t = t0 + step_s * np.arange(n_times)
    row = np.searchsorted(t, grid_t, side="right") - 1  # last row at or before each sample
    src = np.where(row[None, :] >= 0, last[:, np.maximum(row, 0)], -1)
    sampled = np.where(
        src >= 0, np.take_along_axis(free, np.maximum(src, 0), axis=1), np.nan
    ).astype(np.float32)

    max_free = np.where(seen.any(axis=1), np.nanmax(np.where(seen, free, -np.inf), axis=1), 0)
    cap = np.array([meta.get(n, (None, None, None))[0] or 0 for n in ids], dtype=np.int64)
    known = cap > 0
    cap = np.where(known, cap, np.maximum(max_free, 0).astype(np.int64))
    keep = cap > 0
    occ = np.clip(cap[keep, None] - sampled[keep], 0, cap[keep, None]).astype(np.float32)
    occ, _ = remove_glitches(occ, cap[keep])
    series = OccupancySeries(
        np.asarray(ids, dtype=np.str_)[keep], cap[keep], known[keep], t0, float(step_s), occ
    )
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(".tmp.npz")
        np.savez(
            tmp,
            place_ids=series.place_ids,
            capacity=series.capacity,
            capacity_known=series.capacity_known,
            t0_s=series.t0_s,
            step_s=series.step_s,
            occupancy=series.occupancy,
        )
        tmp.replace(cache)
    return series
