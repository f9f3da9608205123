"""The scheduling experiment: every policy and fleet size on one city, and the drone ratio.

Policies (paper §6.3):

* ``ForecastRates`` (ours): routes by ``ForecastRates`` on the objective's matrix and
  reports its forecast; one simulation per objective (the program's three versions);
* ``TTLRates``: routes by ``TTLRates(counts, ttl)``, visiting every cell with parking equally
  often, and reports the program's current matrices (the paper's baseline);
* ``TTLRates-retire``: ``TTLRates`` with ForecastRates' retirement rule (a cell is retired
  only once its empty observations span ``retire_span_s``, 12 h), reporting the program's
  current matrices: the baseline with the same retirement as ours;
* ``PredictOnly``: the same flights as ``TTLRates`` (the same simulation), but reports
  ``ForecastRates``' forecast of the objective in between visits;
* ``ConstRates``: routes by ``ConstRates()`` (every cell, parking or not) and reports the
  program's current matrices.

Fleets. A fleet size is a whole number of drones, or a time-shared fraction ``1/m``
(one drone that flies one sortie in ``m``, ``ScheduleParams.sortie_every``), so that the
error curves extend below one drone.

The drone ratio (:func:`drones_ratio`). Each policy gives a curve of error against fleet
size. Both curves, the baseline's and ours, are made monotone the same way (a running
minimum over fleet size: a fleet can always fly as a smaller one), or neither is
(``monotone=False``). Ours is inverted by linear interpolation into "drones needed for
error e". For each fleet size ``k`` of the baseline, the ratio is
``k / drones_ours(error_baseline(k))``, *measured* where ours' curve brackets the error.
Where ours at its fewest drones is already better than the baseline at ``k``, the ratio is
only a *lower bound* ``k / fewest``; where ours never gets down to the error, only an
*upper bound* ``k / most``. The summary ratio is the median of the measured ratios alone;
the bounds are quoted separately.

Checkpoints. :func:`run_experiment` can write each finished simulation's summary (its
errors and flight figures) to a checkpoint folder, one JSON file per run named by a digest
of the city and the run's parameters; a rerun with the same arguments reads those back
instead of simulating them again, so a long run can be stopped and carried on.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import queue
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from multiprocessing import Manager
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.arrays import IntArray
from skyquery.errors import ParamError
from skyquery.experiments.scheduling.program import OBJECTIVES, TTL_RETIRE
from skyquery.experiments.scheduling.sim import ScheduleParams, SimResult, simulate
from skyquery.experiments.scheduling.truth import GroundTruth

#: The policies, in plotting order.
POLICIES: tuple[str, ...] = ("ForecastRates", "TTLRates", TTL_RETIRE, "PredictOnly", "ConstRates")
#: The baselines a drone ratio is taken against: the paper's, and the one with our retirement.
BASELINES: tuple[str, ...] = ("TTLRates", TTL_RETIRE)
#: The fewest sorties a time-shared drone may fly (one in ``MAX_SORTIE_EVERY``).
MAX_SORTIE_EVERY = 16
#: Bump when a checkpoint's content changes meaning (old files are then not reused).
CHECKPOINT_VERSION = 1
#: How the drone ratio treats the error curves by default.
MONOTONE_NOTE = "running minimum over fleet size, applied to both curves (baseline and ours)"

Progress = Callable[[float, float], None]
#: The runs in ``order="policy"`` (:func:`run_experiment`): the ones the ratios need first.
RUN_ORDER: tuple[str, ...] = (
    "TTLRates",
    "ForecastRates:counts",
    "ForecastRates:open",
    "ForecastRates:total",
    TTL_RETIRE,
    "ConstRates",
)


def fleet_parts(k: float) -> tuple[int, int]:
    """A fleet size as ``(n_drones, sortie_every)``: ``k`` drones, or one drone in ``1/k``.

    Examples
    --------
    >>> fleet_parts(3), fleet_parts(0.5), fleet_parts(0.25)
    ((3, 1), (1, 2), (1, 4))
    """
    bad = ParamError(
        f"expected a fleet size that is a whole number >= 1 or a fraction 1/m "
        f"(m = 2..{MAX_SORTIE_EVERY}), got {k!r}"
    )
    if isinstance(k, bool) or not isinstance(k, int | float) or not math.isfinite(k) or k <= 0:
        raise bad
    if k >= 1:
        if k != int(k):
            raise bad
        return int(k), 1
    m = round(1.0 / k)
    if not 2 <= m <= MAX_SORTIE_EVERY or abs(m * k - 1.0) > 1e-9:
        raise bad
    return 1, m


def fleet_label(k: float) -> str:
    """A fleet size as a job key writes it: ``2``, ``0.5``."""
    return f"{k:g}"


@dataclass(frozen=True)
class ExperimentParams:
    """Which fleets and policies to simulate, and how.

    Parameters
    ----------
    drones : tuple of float
        Fleet sizes: whole numbers >= 1, or time-shared fractions ``1/m``
        (:func:`fleet_parts`).
    policies : tuple of str
        Among :data:`POLICIES`.
    objectives : tuple of str
        Among :data:`~skyquery.experiments.scheduling.program.OBJECTIVES`.
    sim : ScheduleParams
        Everything else of a run (its ``n_drones``, ``sortie_every``, ``rates`` and
        estimates are set per job).
    workers : int
        Processes to run the simulations in (1: in this process).
    """

    drones: tuple[float, ...] = (1, 2, 3, 4, 5, 6)
    policies: tuple[str, ...] = POLICIES
    objectives: tuple[str, ...] = OBJECTIVES
    sim: ScheduleParams = field(default_factory=ScheduleParams)
    workers: int = 1

    def __post_init__(self) -> None:
        if not self.drones:
            raise ParamError("drones must be integers >= 1 or fractions 1/m, got none")
        for k in self.drones:
            fleet_parts(k)
        if len(set(self.drones)) != len(self.drones):
            raise ParamError(f"drones must not repeat, got {self.drones!r}")
        object.__setattr__(self, "drones", tuple(sorted(self.drones)))
        bad = [q for q in self.policies if q not in POLICIES]
        if bad or not self.policies:
            raise ParamError(f"policies must be among {list(POLICIES)}, got {self.policies!r}")
        bad = [o for o in self.objectives if o not in OBJECTIVES]
        if bad or not self.objectives:
            raise ParamError(
                f"objectives must be among {list(OBJECTIVES)}, got {self.objectives!r}"
            )
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise ParamError(f"workers must be an integer >= 1, got {self.workers!r}")


@dataclass(frozen=True)
class Job:
    """One simulation: its key (``"TTLRates/2"``, ``"ForecastRates:counts/0.5"``)."""

    key: str
    params: ScheduleParams


def jobs(params: ExperimentParams) -> list[Job]:
    """The simulations the experiment needs (PredictOnly shares TTLRates' flights)."""
    out: list[Job] = []
    objs = params.objectives
    for k in params.drones:
        n, every = fleet_parts(k)
        base = replace(params.sim, n_drones=n, sortie_every=every)
        tag = fleet_label(k)
        if "TTLRates" in params.policies or "PredictOnly" in params.policies:
            est = tuple(
                e
                for e, pol in (("latest", "TTLRates"), ("forecast", "PredictOnly"))
                if pol in params.policies
            )
            out.append(Job(f"TTLRates/{tag}", replace(base, rates="TTLRates", estimates=est,
                                                      objectives=objs)))  # fmt: skip
        if TTL_RETIRE in params.policies:
            out.append(
                Job(
                    f"{TTL_RETIRE}/{tag}",
                    replace(base, rates=TTL_RETIRE, estimates=("latest",), objectives=objs),
                )
            )
        if "ConstRates" in params.policies:
            out.append(
                Job(
                    f"ConstRates/{tag}",
                    replace(base, rates="ConstRates", estimates=("latest",), objectives=objs),
                )
            )
        if "ForecastRates" in params.policies:
            for o in objs:
                out.append(
                    Job(
                        f"ForecastRates:{o}/{tag}",
                        replace(
                            base,
                            rates="ForecastRates",
                            objective=o,
                            estimates=("forecast",),
                            objectives=(o,),
                        ),
                    )
                )
    return out


@dataclass
class ExperimentResult:
    """Errors per policy, objective and fleet size, and the runs behind them.

    Attributes
    ----------
    drones : tuple of float
    errors : dict
        ``errors[policy][objective]`` is a list of errors, one per fleet size (NaN where
        the run is missing, see ``missing``).
    flights : dict
        ``flights[job key]``: number of flights, and the longest flight over the battery.
    label : str
        The city.
    missing : tuple of str
        Job keys not run (a run stopped before them).
    """

    drones: tuple[float, ...]
    errors: dict[str, dict[str, list[float]]]
    flights: dict[str, dict[str, Any]]
    label: str
    missing: tuple[str, ...] = ()

    def ratio(
        self, objective: str, baseline: str = "TTLRates", *, monotone: bool = True
    ) -> RatioResult:
        """Drones the baseline needs over drones ForecastRates needs, for ``objective``."""
        for policy in (baseline, "ForecastRates"):
            if objective not in self.errors.get(policy, {}):
                raise ParamError(
                    f"the drone ratio needs {policy} runs of {objective!r}, got runs of "
                    f"{sorted(p for p, e in self.errors.items() if objective in e)}"
                )
        return drones_ratio(
            self.drones,
            self.errors[baseline][objective],
            self.errors["ForecastRates"][objective],
            monotone=monotone,
        )

    def ratios(self) -> dict[str, dict[str, RatioResult]]:
        """``ratios[baseline][objective]`` for every baseline and objective that was run."""
        out: dict[str, dict[str, RatioResult]] = {}
        ours = self.errors.get("ForecastRates", {})
        for b in BASELINES:
            if b in self.errors:
                out[b] = {o: self.ratio(o, b) for o in ours if o in self.errors[b]}
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values (``ratios``: against TTLRates; ``ratios_by_baseline``:
        against each baseline run)."""
        out: dict[str, Any] = {
            "city": self.label,
            "drones": list(self.drones),
            "errors": self.errors,
            "flights": self.flights,
            "missing": list(self.missing),
        }
        by = self.ratios()
        if "TTLRates" in by:
            out["ratios"] = {o: r.to_dict() for o, r in by["TTLRates"].items()}
        if by:
            out["ratios_by_baseline"] = {
                b: {o: r.to_dict() for o, r in per.items()} for b, per in by.items()
            }
            out["ratio_curves"] = MONOTONE_NOTE
        return out


#: What a per-fleet ratio is: measured (ours brackets the error), or only a bound.
RATIO_KINDS: tuple[str, ...] = ("measured", "lower", "upper", "missing")


@dataclass(frozen=True)
class RatioResult:
    """The drone ratio of one objective (see the module docstring).

    Attributes
    ----------
    ratio : float
        Median of the measured per-fleet ratios (NaN when none is measured).
    drones : tuple of float
        The baseline's fleet sizes.
    per_k : tuple of float
        One per baseline fleet size: the ratio, or the bound (NaN where missing).
    kind : tuple of str
        Per fleet size, among :data:`RATIO_KINDS`: ``lower`` (ours at its fewest drones is
        already better: the ratio is at least ``per_k``), ``upper`` (ours never gets down
        to the error: at most ``per_k``), ``missing`` (no run of the baseline at ``k``).
    monotone : bool
        Whether both curves were made monotone (a running minimum) first.
    """

    ratio: float
    drones: tuple[float, ...]
    per_k: tuple[float, ...]
    kind: tuple[str, ...]
    monotone: bool = True

    @property
    def lower_bound(self) -> tuple[bool, ...]:
        """Where the ratio is only a lower bound."""
        return tuple(k == "lower" for k in self.kind)

    def _of(self, kind: str) -> dict[str, float]:
        rows = zip(self.drones, self.per_k, self.kind, strict=True)
        return {fleet_label(k): r for k, r, w in rows if w == kind}

    def to_dict(self) -> dict[str, Any]:
        """Plain values (NaN as None); measured ratios and bounds apart."""
        return {
            "ratio": None if math.isnan(self.ratio) else self.ratio,
            "per_k": [None if math.isnan(r) else r for r in self.per_k],
            "kind": list(self.kind),
            "measured": self._of("measured"),
            "lower_bounds": self._of("lower"),
            "upper_bounds": self._of("upper"),
            "monotone": self.monotone,
            "summary": "median of the measured ratios; bounds are not in it",
        }


def _curve(drones: Sequence[float], errors: Sequence[float], monotone: bool) -> tuple[Any, Any]:
    """The finite points of a curve, made monotone (running minimum) if asked."""
    k = np.asarray(drones, np.float64)
    e = np.asarray(errors, np.float64)
    ok = np.isfinite(e)
    k, e = k[ok], e[ok]
    if monotone and len(e):
        e = np.minimum.accumulate(e)
    return k, e


def drones_needed(
    drones: Sequence[float], errors: Sequence[float], error: float, *, monotone: bool = True
) -> float:
    """Fleet size that reaches ``error`` on a curve, by linear interpolation (NaN: never).

    The curve is made monotone first (the running minimum over fleet sizes) unless
    ``monotone=False``; NaN points (runs not made) are left out. At or above the error of
    the fewest drones the answer is that fewest number.

    Examples
    --------
    >>> drones_needed([1, 2, 4], [10.0, 6.0, 2.0], 4.0)
    3.0
    >>> drones_needed([1, 2, 4], [10.0, 6.0, 2.0], 12.0), drones_needed([1, 2], [3.0, 2.0], 1.0)
    (1.0, nan)
    """
    k, e = _curve(drones, errors, monotone)
    if len(e) == 0 or error < e.min():
        return float("nan")
    if error >= e[0]:
        return float(k[0])
    # the first point at or below the error, interpolated from the point before it
    hi = int(np.flatnonzero(e <= error)[0])
    lo = hi - 1
    if e[lo] == e[hi]:
        return float(k[hi])
    frac = (e[lo] - error) / (e[lo] - e[hi])
    return float(k[lo] + frac * (k[hi] - k[lo]))


def drones_ratio(
    drones: Sequence[float],
    baseline: Sequence[float],
    ours: Sequence[float],
    *,
    monotone: bool = True,
) -> RatioResult:
    """Per baseline fleet size ``k``: ``k / drones_needed(ours, baseline[k])``, or a bound;
    and the median of the measured ones.

    Examples
    --------
    >>> r = drones_ratio([1, 2, 4], [8.0, 6.0, 4.0], [6.0, 4.0, 2.0])
    >>> r.per_k, r.kind, r.ratio
    ((1.0, 2.0, 2.0), ('lower', 'measured', 'measured'), 2.0)
    """
    per: list[float] = []
    kind: list[str] = []
    _kb, e_base = _curve(drones, baseline, monotone)
    base_of = dict(zip(_kb.tolist(), e_base.tolist(), strict=True))
    k_ours, e_ours = _curve(drones, ours, monotone)
    for k in drones:
        err = base_of.get(float(k))
        if err is None or len(e_ours) == 0:
            per.append(float("nan"))
            kind.append("missing")
        elif err > e_ours[0]:
            per.append(float(k) / float(k_ours[0]))
            kind.append("lower")
        elif err < e_ours.min():
            per.append(float(k) / float(k_ours[-1]))
            kind.append("upper")
        else:
            per.append(float(k) / drones_needed(k_ours, e_ours, err, monotone=monotone))
            kind.append("measured")
    measured = [r for r, w in zip(per, kind, strict=True) if w == "measured"]
    return RatioResult(
        float(np.median(measured)) if measured else float("nan"),
        tuple(float(k) for k in drones),
        tuple(per),
        tuple(kind),
        monotone,
    )


def truth_digest(truth: GroundTruth) -> str:
    """A digest of a city: its label, grid, parking cells, time axis and values."""
    h = hashlib.sha256()
    h.update(str(getattr(truth, "label", type(truth).__name__)).encode())
    h.update(repr((truth.grid.origin_m, truth.grid.cell_m, truth.grid.shape)).encode())
    cells = np.asarray(truth.cell_ids, np.int64)
    h.update(cells.tobytes())
    times = getattr(truth, "times_s", None)
    if times is None:
        times = np.linspace(truth.start_s, truth.end_s, 257)
    times = np.asarray(times, np.float64)
    h.update(times.tobytes())
    occ = getattr(truth, "occupancy", None)
    values = truth.value(cells[None, :], times[:, None]) if occ is None else occ
    h.update(np.ascontiguousarray(np.asarray(values, np.float64)).tobytes())
    return h.hexdigest()


@dataclass(frozen=True)
class Checkpoint:
    """A folder of finished runs' summaries, one JSON file per run.

    A file is named by the job key and a digest of the city (:func:`truth_digest`), the
    run's parameters (``repr`` of its :class:`ScheduleParams`) and
    :data:`CHECKPOINT_VERSION`, so a changed city or setting never reuses an old run.
    """

    folder: Path
    city: str

    def digest(self, job: Job) -> str:
        """The run's digest."""
        text = f"{CHECKPOINT_VERSION}|{self.city}|{job.key}|{job.params!r}"
        return hashlib.sha256(text.encode()).hexdigest()

    def path(self, job: Job) -> Path:
        """The run's file."""
        name = job.key.replace("/", "_").replace(":", "-")
        return self.folder / f"{name}-{self.digest(job)[:16]}.json"

    def load(self, job: Job) -> dict[str, Any] | None:
        """The run's summary, or None when it is not there (or is of another run)."""
        path = self.path(job)
        if not path.is_file():
            return None
        doc = json.loads(path.read_text())
        if doc.get("digest") != self.digest(job):
            return None
        summary: dict[str, Any] = doc["summary"]
        return summary

    def save(self, job: Job, summary: dict[str, Any]) -> Path:
        """Write the run's summary (atomically: a stopped run leaves no half file)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.path(job)
        tmp = path.with_suffix(".tmp")
        doc = {"key": job.key, "digest": self.digest(job), "summary": summary}
        tmp.write_text(json.dumps(doc, indent=1, allow_nan=True) + "\n")
        os.replace(tmp, path)
        return path


def summarize(
    r: SimResult, parking: IntArray | None = None, band: IntArray | None = None
) -> dict[str, Any]:
    """What :func:`collect` needs of a run: its errors and its flight figures.

    ``mae["estimate:objective"]`` is the error; ``flights`` holds the number of flights
    and visits, the longest flight over the battery, how busy the fleet was
    (``fly_fraction``: flight time over fleet size x simulated time; 2/3 is the most a 1 h
    battery with a 30 min recharge allows) and, given the parking cells and their
    ``band``, the mean visits per cell of each band (``visits_per_band``).
    """
    span = r.params.duration_s or float(r.flight_land_s.max(initial=0.0))
    entry: dict[str, Any] = {
        "flights": float(len(r.flight_drone)),
        "visits": float(len(r.visit_cell)),
        "max_over_battery_s": float(
            (r.flight_duration_s - r.params.battery_s).max(initial=-r.params.battery_s)
        ),
        "fly_fraction": float(r.flight_duration_s.sum() / (r.params.fleet * span)),
    }
    if parking is not None and band is not None and len(parking):
        pos = np.searchsorted(parking, r.visit_cell)
        ok = (pos < len(parking)) & (parking[np.minimum(pos, len(parking) - 1)] == r.visit_cell)
        per_cell = np.bincount(pos[ok], minlength=len(parking)).astype(np.float64)
        n_band = int(band.max()) + 1
        sums = np.bincount(band, per_cell, minlength=n_band)
        counts = np.maximum(np.bincount(band, minlength=n_band), 1)
        entry["visits_per_band"] = (sums / counts).tolist()
    mae = {f"{e}:{o}": r.mae(e, o) for e, o in r.errors}
    return {"mae": mae, "flights": entry}


def _run_job(
    truth: GroundTruth, job: Job, parking: IntArray, band: IntArray | None, q: Any = None
) -> tuple[str, dict[str, Any]]:
    def tick(done: float, total: float) -> None:
        if q is not None:
            q.put((job.key, done))

    res = simulate(truth, job.params, tick if q is not None else None)
    return job.key, summarize(res, parking, band)


def run_experiment(
    truth: GroundTruth,
    params: ExperimentParams,
    on_progress: Progress | None = None,
    *,
    checkpoint: str | Path | None = None,
    stop_at_s: float | None = None,
    order: str = "fleet",
) -> ExperimentResult:
    """Simulate every job and collect the errors.

    ``on_progress(done_s, total_s)`` gets simulated seconds summed over all jobs (those
    read from a checkpoint count as done). With ``checkpoint`` (a folder), each finished
    run is written there and runs found there are not simulated again (:class:`Checkpoint`).
    With ``stop_at_s`` (a ``time.time()``), no run starts after that moment; the runs not
    made are the result's ``missing``. ``order``: ``fleet`` runs every policy of the
    smallest fleet first; ``policy`` every fleet of one run first, in :data:`RUN_ORDER`
    (TTLRates, then ForecastRates on counts, ...), so that a run stopped early has whole
    curves, and so whole ratios, for the first objectives.
    """
    if order not in ("fleet", "policy"):
        raise ParamError(f"order must be 'fleet' or 'policy', got {order!r}")
    todo = jobs(params)
    span = truth.end_s - truth.start_s
    per_job = span if params.sim.duration_s is None else min(span, params.sim.duration_s)
    total = per_job * len(todo)
    band_of = getattr(truth, "band", None)
    parking = np.asarray(truth.cell_ids, np.int64)
    band = None if band_of is None else np.asarray(band_of, np.int64)
    ckpt = None if checkpoint is None else Checkpoint(Path(checkpoint), truth_digest(truth))
    results: dict[str, dict[str, Any]] = {}
    if ckpt is not None:
        for job in todo:
            found = ckpt.load(job)
            if found is not None:
                results[job.key] = found
    left = [j for j in todo if j.key not in results]
    if order == "policy":
        rank = {kind: i for i, kind in enumerate(RUN_ORDER)}
        left.sort(key=lambda j: rank.get(j.key.split("/")[0], len(rank)))  # stable: by fleet
    by_key = {j.key: j for j in todo}

    def finish(key: str, summary: dict[str, Any]) -> None:
        results[key] = summary
        if ckpt is not None:
            ckpt.save(by_key[key], summary)

    def may_start() -> bool:
        return stop_at_s is None or time.time() < stop_at_s

    if params.workers == 1:
        for job in left:
            if not may_start():
                break
            done = per_job * len(results)

            def tick(d: float, _t: float, base: float = done) -> None:
                if on_progress is not None:
                    on_progress(base + d, total)

            res = simulate(truth, job.params, tick)
            finish(job.key, summarize(res, parking, band))
    else:
        with Manager() as mgr:
            q = mgr.Queue()
            progress = {j.key: per_job if j.key in results else 0.0 for j in todo}
            with ProcessPoolExecutor(max_workers=params.workers) as pool:
                waiting = list(left)
                pending: set[Future[tuple[str, dict[str, Any]]]] = set()
                while waiting or pending:
                    while waiting and len(pending) < params.workers and may_start():
                        j = waiting.pop(0)
                        pending.add(pool.submit(_run_job, truth, j, parking, band, q))
                    if not may_start():
                        waiting.clear()
                    try:
                        key, d = q.get(timeout=0.2)
                        progress[key] = max(progress[key], d)
                    except queue.Empty:
                        pass
                    for f in [f for f in pending if f.done()]:
                        pending.discard(f)
                        key, summary = f.result()
                        finish(key, summary)
                        progress[key] = per_job
                    if on_progress is not None:
                        on_progress(sum(progress.values()), total)
    return collect(
        params,
        results,
        getattr(truth, "label", type(truth).__name__),
        parking,
        band,
    )


def collect(
    params: ExperimentParams,
    results: dict[str, SimResult] | dict[str, dict[str, Any]],
    label: str,
    parking: IntArray | None = None,
    band: IntArray | None = None,
) -> ExperimentResult:
    """Errors per policy and objective from the runs of :func:`jobs`.

    ``results`` maps job keys to runs or to their :func:`summarize` summaries; a job
    without an entry gives NaN errors and is listed in ``missing``.
    """
    summaries = {
        key: summarize(r, parking, band) if isinstance(r, SimResult) else r
        for key, r in results.items()
    }
    nan = float("nan")

    def mae(key: str, estimate: str, objective: str) -> float:
        s = summaries.get(key)
        return nan if s is None else float(s["mae"][f"{estimate}:{objective}"])

    errors: dict[str, dict[str, list[float]]] = {}
    for pol in params.policies:
        errors[pol] = {}
        for o in params.objectives:
            row = []
            for k in params.drones:
                tag = fleet_label(k)
                if pol == "ForecastRates":
                    row.append(mae(f"ForecastRates:{o}/{tag}", "forecast", o))
                elif pol == "PredictOnly":
                    row.append(mae(f"TTLRates/{tag}", "forecast", o))
                else:
                    row.append(mae(f"{pol}/{tag}", "latest", o))
            errors[pol][o] = row
    flights = {key: s["flights"] for key, s in summaries.items()}
    missing = tuple(j.key for j in jobs(params) if j.key not in summaries)
    return ExperimentResult(params.drones, errors, flights, label, missing)


#: Axis labels of the objectives.
OBJECTIVE_LABELS = {
    "counts": "parked cars per cell (MAE)",
    "open": "regions >= half open (MAE)",
    "total": "total cars per cell (MAE)",
}


def error_table(result: ExperimentResult, title: str) -> Any:
    """The mean absolute errors as a rich table: a row per policy and objective, a column
    per fleet size."""
    from rich.table import Table

    table = Table(title=f"{title} ({result.label})")
    table.add_column("policy")
    table.add_column("objective")
    for k in result.drones:
        table.add_column(f"{k} drone{'s' if k > 1 else ''}", justify="right")
    for pol, per in result.errors.items():
        for obj, errs in per.items():
            table.add_row(pol, obj, *(f"{e:.3f}" for e in errs))
    return table


#: A panel whose errors span more than this factor gets a logarithmic error axis.
LOG_SPAN = 5.0


def _minor_label(v: float, _pos: object = None) -> str:
    """A log axis' minor tick label at 2, 3 and 5 times a power of ten, else none."""
    if v <= 0:
        return ""
    lead = round(v / 10 ** math.floor(math.log10(v)))
    return f"{v:g}" if lead in (2, 3, 5) else ""


def plot(result: ExperimentResult, path: str | Path) -> Path:
    """Drones against error, one panel per objective, one line per policy (a PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    objs = list(next(iter(result.errors.values())))
    fig, axes = plt.subplots(1, len(objs), figsize=(4.2 * len(objs), 3.6), squeeze=False)
    styles = {
        "ForecastRates": "o-",
        "TTLRates": "s--",
        TTL_RETIRE: "D--",
        "PredictOnly": "^-.",
        "ConstRates": "x:",
    }
    for ax, o in zip(axes[0], objs, strict=True):
        for pol, per in result.errors.items():
            ax.plot(per[o], result.drones, styles.get(pol, "o-"), label=pol)
        label = OBJECTIVE_LABELS.get(o, o)
        vals = [v for per in result.errors.values() for v in per[o] if v > 0]
        if vals and max(vals) / min(vals) > LOG_SPAN:
            # The total's errors span 35..400 cars: a linear axis squeezes the large fleets.
            ax.set_xscale("log")
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
            ax.xaxis.set_minor_formatter(FuncFormatter(_minor_label))
            label += " (log scale)"
        ax.set_xlabel(label)
        ax.set_ylabel("drones")
        ax.set_yticks(list(result.drones))  # the fleet sizes run (1/m: time-shared)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    sep = " " if len(objs) > 1 else "\n"
    fig.suptitle(f"Scheduling: error against fleet size{sep}({result.label})", fontsize=10)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
