"""The scheduling experiment: every policy and fleet size on one city, and the drone ratio.

Policies (paper §6.3):

* ``ForecastRates`` (ours): routes by ``ForecastRates`` on the objective's matrix and
  reports its forecast; one simulation per objective (the program's three versions);
* ``TTLRates``: routes by ``TTLRates(counts, ttl)``, visiting every cell with parking equally
  often, and reports the program's current matrices;
* ``PredictOnly``: the same flights as ``TTLRates`` (the same simulation), but reports
  ``ForecastRates``' forecast of the objective in between visits;
* ``ConstRates``: routes by ``ConstRates()`` (every cell, parking or not) and reports the
  program's current matrices.

The drone ratio. Each policy gives a curve of error against fleet size. Made monotone (a
running minimum over fleet sizes), ForecastRates' curve is inverted by linear
interpolation into "drones needed for error e". For each fleet size ``k`` of the baseline,
the ratio is ``k / drones_ours(error_baseline(k))``. Where ForecastRates with the fewest
drones is already better than the baseline at ``k``, the drones it needs are taken as that
fewest number, so the ratio is a lower bound (flagged); where ForecastRates never reaches
the error, that ``k`` gives no ratio. The summary ratio is the median over ``k``.
"""

from __future__ import annotations

import math
import queue
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from multiprocessing import Manager
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.arrays import IntArray
from skyquery.errors import ParamError
from skyquery.experiments.scheduling.program import OBJECTIVES
from skyquery.experiments.scheduling.sim import ScheduleParams, SimResult, simulate
from skyquery.experiments.scheduling.truth import GroundTruth

#: The policies, in plotting order.
POLICIES: tuple[str, ...] = ("ForecastRates", "TTLRates", "PredictOnly", "ConstRates")

Progress = Callable[[float, float], None]


@dataclass(frozen=True)
class ExperimentParams:
    """Which fleets and policies to simulate, and how.

    Parameters
    ----------
    drones : tuple of int
        Fleet sizes (each >= 1).
    policies : tuple of str
        Among :data:`POLICIES`.
    objectives : tuple of str
        Among :data:`~skyquery.experiments.scheduling.program.OBJECTIVES`.
    sim : ScheduleParams
        Everything else of a run (its ``n_drones``, ``rates`` and estimates are set per job).
    workers : int
        Processes to run the simulations in (1: in this process).
    """

    drones: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
    policies: tuple[str, ...] = POLICIES
    objectives: tuple[str, ...] = OBJECTIVES
    sim: ScheduleParams = field(default_factory=ScheduleParams)
    workers: int = 1

    def __post_init__(self) -> None:
        if not self.drones or any(
            isinstance(k, bool) or not isinstance(k, int) or k < 1 for k in self.drones
        ):
            raise ParamError(f"drones must be integers >= 1, got {self.drones!r}")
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
    """One simulation: its key (``"TTLRates"``, ``"ConstRates"``, ``"ForecastRates:counts"``)."""

    key: str
    params: ScheduleParams


def jobs(params: ExperimentParams) -> list[Job]:
    """The simulations the experiment needs (PredictOnly shares TTLRates' flights)."""
    out: list[Job] = []
    objs = params.objectives
    for k in params.drones:
        base = replace(params.sim, n_drones=k)
        if "TTLRates" in params.policies or "PredictOnly" in params.policies:
            est = tuple(
                e
                for e, pol in (("latest", "TTLRates"), ("forecast", "PredictOnly"))
                if pol in params.policies
            )
            out.append(Job(f"TTLRates/{k}", replace(base, rates="TTLRates", estimates=est,
                                                    objectives=objs)))  # fmt: skip
        if "ConstRates" in params.policies:
            out.append(
                Job(
                    f"ConstRates/{k}",
                    replace(base, rates="ConstRates", estimates=("latest",), objectives=objs),
                )
            )
        if "ForecastRates" in params.policies:
            for o in objs:
                out.append(
                    Job(
                        f"ForecastRates:{o}/{k}",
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
    drones : tuple of int
    errors : dict
        ``errors[policy][objective]`` is a list of errors, one per fleet size.
    flights : dict
        ``flights[job key]``: number of flights, and the longest flight over the battery.
    label : str
        The city.
    """

    drones: tuple[int, ...]
    errors: dict[str, dict[str, list[float]]]
    flights: dict[str, dict[str, Any]]
    label: str

    def ratio(self, objective: str, baseline: str = "TTLRates") -> RatioResult:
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
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values."""
        out: dict[str, Any] = {
            "city": self.label,
            "drones": list(self.drones),
            "errors": self.errors,
            "flights": self.flights,
        }
        if "ForecastRates" in self.errors and "TTLRates" in self.errors:
            out["ratios"] = {
                o: self.ratio(o).to_dict()
                for o in self.errors["ForecastRates"]
                if o in self.errors["TTLRates"]
            }
        return out


@dataclass(frozen=True)
class RatioResult:
    """The drone ratio of one objective (see the module docstring).

    Attributes
    ----------
    ratio : float
        Median of the per-fleet ratios (NaN when none is defined).
    per_k : tuple of float
        One per baseline fleet size (NaN where ours never reaches the error).
    lower_bound : tuple of bool
        Where the ratio is a lower bound (ours at its fewest drones is already better).
    """

    ratio: float
    per_k: tuple[float, ...]
    lower_bound: tuple[bool, ...]

    def to_dict(self) -> dict[str, Any]:
        """Plain values (NaN as None)."""
        return {
            "ratio": None if math.isnan(self.ratio) else self.ratio,
            "per_k": [None if math.isnan(r) else r for r in self.per_k],
            "lower_bound": list(self.lower_bound),
        }


def drones_needed(drones: Sequence[int], errors: Sequence[float], error: float) -> float:
    """Fleet size that reaches ``error`` on a curve, by linear interpolation (NaN: never).

    The curve is made monotone first (the running minimum over fleet sizes). Below the
    fewest drones the answer is that fewest number.

    Examples
    --------
    >>> drones_needed([1, 2, 4], [10.0, 6.0, 2.0], 4.0)
    3.0
    >>> drones_needed([1, 2, 4], [10.0, 6.0, 2.0], 12.0), drones_needed([1, 2], [3.0, 2.0], 1.0)
    (1.0, nan)
    """
    k = np.asarray(drones, np.float64)
    e = np.minimum.accumulate(np.asarray(errors, np.float64))
    if error >= e[0]:
        return float(k[0])
    if error < e[-1]:
        return float("nan")
    # e is non-increasing: find the first point at or below the error and interpolate.
    hi = int(np.flatnonzero(e <= error)[0])
    lo = hi - 1
    if e[lo] == e[hi]:
        return float(k[hi])
    frac = (e[lo] - error) / (e[lo] - e[hi])
    return float(k[lo] + frac * (k[hi] - k[lo]))


def drones_ratio(
    drones: Sequence[int], baseline: Sequence[float], ours: Sequence[float]
) -> RatioResult:
    """Per baseline fleet size ``k``: ``k / drones_needed(ours, baseline[k])``; and the median.

    Examples
    --------
    >>> r = drones_ratio([1, 2, 4], [8.0, 6.0, 4.0], [6.0, 4.0, 2.0])
    >>> r.per_k, r.lower_bound, r.ratio
    ((1.0, 2.0, 2.0), (True, False, False), 2.0)
    """
    per: list[float] = []
    lower: list[bool] = []
    e_ours = np.minimum.accumulate(np.asarray(ours, np.float64))
    for k, err in zip(drones, baseline, strict=True):
        need = drones_needed(drones, ours, float(err))
        per.append(float(k) / need if not math.isnan(need) else float("nan"))
        lower.append(bool(not math.isnan(need) and err > e_ours[0]))
    arr = np.asarray(per)
    ok = np.isfinite(arr)
    return RatioResult(
        float(np.median(arr[ok])) if ok.any() else float("nan"), tuple(per), tuple(lower)
    )


def _run_job(truth: GroundTruth, job: Job, q: Any = None) -> tuple[str, SimResult]:
    def tick(done: float, total: float) -> None:
        if q is not None:
            q.put((job.key, done))

    return job.key, simulate(truth, job.params, tick if q is not None else None)


def run_experiment(
    truth: GroundTruth, params: ExperimentParams, on_progress: Progress | None = None
) -> ExperimentResult:
    """Simulate every job and collect the errors.

    ``on_progress(done_s, total_s)`` gets simulated seconds summed over all jobs.
    """
    todo = jobs(params)
    span = truth.end_s - truth.start_s
    per_job = span if params.sim.duration_s is None else min(span, params.sim.duration_s)
    total = per_job * len(todo)
    results: dict[str, SimResult] = {}
    if params.workers == 1:
        done = 0.0
        for job in todo:

            def tick(d: float, _t: float, base: float = done) -> None:
                if on_progress is not None:
                    on_progress(base + d, total)

            results[job.key] = simulate(truth, job.params, tick)
            done += per_job
    else:
        with Manager() as mgr:
            q = mgr.Queue()
            progress = {j.key: 0.0 for j in todo}
            with ProcessPoolExecutor(max_workers=params.workers) as pool:
                futs = [pool.submit(_run_job, truth, j, q) for j in todo]
                pending = set(futs)
                while pending:
                    try:
                        key, d = q.get(timeout=0.2)
                        progress[key] = max(progress[key], d)
                    except queue.Empty:
                        pass
                    for f in [f for f in pending if f.done()]:
                        pending.discard(f)
                        key, res = f.result()
                        results[key] = res
                        progress[key] = per_job
                    if on_progress is not None:
                        on_progress(sum(progress.values()), total)
    band = getattr(truth, "band", None)
    return collect(
        params,
        results,
        getattr(truth, "label", type(truth).__name__),
        np.asarray(truth.cell_ids, np.int64),
        None if band is None else np.asarray(band, np.int64),
    )


def collect(
    params: ExperimentParams,
    results: dict[str, SimResult],
    label: str,
    parking: IntArray | None = None,
    band: IntArray | None = None,
) -> ExperimentResult:
    """Errors per policy and objective from the runs of :func:`jobs`.

    Each run's ``flights`` entry also says how busy the fleet was (``fly_fraction``: flight
    time over drones x simulated time; 2/3 is the most a 1 h battery with a 30 min recharge
    allows) and, given the parking cells and their ``band``, the mean visits per cell of
    each band (``visits_per_band``).
    """
    errors: dict[str, dict[str, list[float]]] = {}
    for pol in params.policies:
        errors[pol] = {}
        for o in params.objectives:
            row = []
            for k in params.drones:
                if pol == "ForecastRates":
                    row.append(results[f"ForecastRates:{o}/{k}"].mae("forecast", o))
                elif pol == "PredictOnly":
                    row.append(results[f"TTLRates/{k}"].mae("forecast", o))
                else:
                    row.append(results[f"{pol}/{k}"].mae("latest", o))
            errors[pol][o] = row
    flights: dict[str, dict[str, Any]] = {}
    for key, r in results.items():
        span = r.params.duration_s or float(r.flight_land_s.max(initial=0.0))
        entry: dict[str, Any] = {
            "flights": float(len(r.flight_drone)),
            "visits": float(len(r.visit_cell)),
            "max_over_battery_s": float(
                (r.flight_duration_s - r.params.battery_s).max(initial=-r.params.battery_s)
            ),
            "fly_fraction": float(r.flight_duration_s.sum() / (r.params.n_drones * span)),
        }
        if parking is not None and band is not None and len(parking):
            pos = np.searchsorted(parking, r.visit_cell)
            ok = (pos < len(parking)) & (parking[np.minimum(pos, len(parking) - 1)] == r.visit_cell)
            per_cell = np.bincount(pos[ok], minlength=len(parking)).astype(np.float64)
            n_band = int(band.max()) + 1
            sums = np.bincount(band, per_cell, minlength=n_band)
            counts = np.maximum(np.bincount(band, minlength=n_band), 1)
            entry["visits_per_band"] = (sums / counts).tolist()
        flights[key] = entry
    return ExperimentResult(params.drones, errors, flights, label)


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
    styles = {"ForecastRates": "o-", "TTLRates": "s--", "PredictOnly": "^-.", "ConstRates": "x:"}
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
        ax.set_yticks(list(result.drones))  # fleets are whole drones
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
