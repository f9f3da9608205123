"""``skyquery process``: each flight through ingest, alignment, detection and the engine's
incremental update, resumably, on one machine or a Ray cluster.

The stages, per flight, in order:

1. **ingest** (:func:`skyquery.store.ingest_flight_dir`): idempotent by flight id, one
   transaction; a flight of another region than the store's is refused first;
2. **align** (:func:`skyquery.align.run.align_flight`, the fast method by default): the
   frames, the region's global groups after the flight and the stage's mark commit as one
   (:func:`skyquery.store.stages.commit_alignment`). The fast methods align a region's
   flights in the order given, each against the map of the ones before (the paper's
   co-registration), so a region's alignments form a chain; regions are independent;
3. **detect**: every registered detector a program names (``ObjectDetection(Video,
   'NAME')``, through ``--model`` aliases), on the flight's frames with the alignment's
   estimated poses. A job writes its detections in parts of 256 frames
   beside the store and returns their paths, so memory holds one part on any flight; one
   model's parts and its mark commit as one transaction
   (:func:`skyquery.store.stages.commit_detection_parts`). Detection of a flight starts as
   soon as it is aligned, beside the next alignment;
4. **engine**: the programs' incremental update over every flight whose stages are all done
   (:func:`skyquery.pipeline.context.run_store`: outputs and operator state together).

**Resumable.** Every write is one transaction that carries its stage's mark, and every
stage skips what is marked, so a run killed at any point (SIGKILL included) and run again
carries on with no duplicated and no lost rows.

**Executors** (:mod:`skyquery.pipeline.executors`): the alignments and detections run in
process, in a process pool or on Ray; only this process writes the store, in flight order,
so every executor writes the same tables.

**Bad input** (a corrupt video, telemetry that does not cover the video, a flight of
another region) stops that flight with one error line in the report; the other flights go
on, and their rows are as they would be without it.
"""

from __future__ import annotations

import contextlib
import math
import shutil
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from skyquery.align.frames_table import FramesTable
from skyquery.align.global_ import GlobalGroups
from skyquery.align.run import METHODS, align_flight, align_params
from skyquery.engine.ops.detection import GROUNDTRUTH, GroundTruthParams
from skyquery.engine.plan import plan_project
from skyquery.engine.project import Project
from skyquery.engine.runner import RunParams
from skyquery.errors import NotFoundError, ParamError, SkyQueryError
from skyquery.flight.io import read_flight_dir
from skyquery.pipeline.executors import Executor, Future, InProcess
from skyquery.store import Catalog, ingest_flight_dir
from skyquery.store.catalog import check_store_path
from skyquery.store.groups import load_groups
from skyquery.store.models import registered_models
from skyquery.store.stages import commit_alignment, commit_detection_parts, done

#: The stages, in order; a progress callback gets one of these names.
STAGES = ("ingest", "align", "detect", "engine")

#: ``progress(stage, done, total)``: after each unit of a stage (a flight; a flight and
#: model for detection).
StageProgress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class ProcessParams:
    """How ``skyquery process`` aligns and detects.

    Parameters
    ----------
    method : str
        The aligner (:data:`skyquery.align.run.METHODS`; the fast method by default).
    scale : float
        Processing scale of the frames for alignment (0 < scale <= 2).
    align_sample_fps, detect_sample_fps : float or None
        Align or detect only this many frames per second (None: every frame).
    models : mapping
        Model aliases, as ``skyquery run --model``: a program's name -> a registered
        model or ``'groundtruth'``.
    detect_batch : int
        Frames per detector batch.
    min_scores : mapping
        The lowest detection score kept, per registered model name (a detector's
        operating point); a model not named keeps every peak above its detector's
        default (:class:`skyquery.detect.infer.PeakParams`).
    """

    method: str = "fast"
    scale: float = 0.25
    align_sample_fps: float | None = None
    detect_sample_fps: float | None = None
    models: Mapping[str, str] = field(default_factory=dict)
    detect_batch: int = 8
    min_scores: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ParamError(f"expected --align in {', '.join(METHODS)}, got {self.method!r}")
        if not (isinstance(self.scale, int | float) and math.isfinite(self.scale)):
            raise ParamError(f"expected --scale as a number in (0, 2], got {self.scale!r}")
        if not 0 < self.scale <= 2:
            raise ParamError(f"expected --scale in (0, 2], got {self.scale:g}")
        for name, v in (("align", self.align_sample_fps), ("detect", self.detect_sample_fps)):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ParamError(f"expected --{name}-sample-fps > 0, got {v:g}")
        if not (isinstance(self.detect_batch, int) and self.detect_batch >= 1):
            raise ParamError(f"expected a detector batch >= 1, got {self.detect_batch!r}")
        for name, v in self.min_scores.items():
            if not (isinstance(v, int | float) and 0.0 <= v < 1.0):
                raise ParamError(f"expected the min score of model {name!r} in [0, 1), got {v!r}")


@dataclass
class FlightOutcome:
    """What ``process`` did with one flight directory.

    ``stages`` maps each stage reached to ``"done"`` (now) or ``"already"`` (an earlier
    run); ``error`` is the one-line reason the flight stopped, or None.
    """

    path: Path
    flight_id: str | None = None
    region: str | None = None
    stages: dict[str, str] = field(default_factory=dict)
    error: str | None = None

    @property
    def ok(self) -> bool:
        """The flight went through every stage it needed."""
        return self.error is None


@dataclass
class ProcessReport:
    """Every flight's outcome and, with programs, the engine's update."""

    flights: list[FlightOutcome]
    detect_models: tuple[str, ...] = ()
    engine_new: int = 0
    engine_total: int = 0
    outputs: dict[str, Any] = field(default_factory=dict)

    @property
    def failed(self) -> list[FlightOutcome]:
        """The flights that stopped with an error."""
        return [f for f in self.flights if not f.ok]


# ----------------------------------------------------------------- worker functions
# Module-level and on plain arguments, so that a process pool or Ray can run them.


def align_job(
    root: str,
    method: str,
    scale: float,
    sample_fps: float | None,
    groups: dict[str, Any] | None,
) -> tuple[FramesTable, dict[str, Any] | None]:
    """Align one flight directory against ``groups`` (a region's map as columns).

    Returns its frames table and, for the fast methods, the map after the flight.
    """
    fd = read_flight_dir(root)
    res = align_flight(
        fd,
        method,
        align_params(method, scale),
        global_groups=lambda: None if groups is None else GlobalGroups.from_columns(groups),
        world_of_seed=_sim_world,
        sample_fps=sample_fps,
    )
    return res.table, None if res.groups is None else res.groups.to_columns()


def detect_job(
    root: str,
    frames: FramesTable,
    model_dir: str,
    batch: int,
    sample_fps: float | None,
    min_score: float | None,
    spill_dir: str,
    part_frames: int | None = None,
) -> list[str]:
    """One model's detections of a flight, placed with ``frames``, written into
    ``spill_dir`` in parts of ``part_frames`` frames (default
    :data:`skyquery.detect.infer.PART_FRAMES`); the parts' paths, in order.

    The job holds one part in memory, whatever the flight's length, and returns only
    paths, so that a pool worker or a Ray task sends no detections back; the writer reads
    the parts one at a time (:func:`read_part`) into one transaction. ``spill_dir`` must
    be a folder both can reach (on a cluster, shared disk, as the flights are). With
    ``min_score``, only the peaks scoring at least that. At least one part is written,
    empty when nothing was detected.
    """
    import numpy as np

    from skyquery.detect.infer import PART_FRAMES, PeakParams, iter_detect_parts, load_detector

    peaks = None if min_score is None else PeakParams(min_score=min_score)
    det = load_detector(model_dir, threads=1, peaks=peaks)
    out = Path(spill_dir)
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("part-*.npz"):  # a killed earlier attempt's parts
        old.unlink()
    paths: list[str] = []
    parts = iter_detect_parts(read_flight_dir(root), frames, det, batch_size=batch,
                              sample_fps=sample_fps,
                              part_frames=part_frames or PART_FRAMES)  # fmt: skip
    for k, cols in enumerate(parts):
        # Strings as fixed-width unicode, so the part loads without pickle.
        arrays: dict[str, Any] = {}
        for name, v in cols.items():
            a = np.asarray(v)
            arrays[name] = a.astype(str) if a.dtype == object else a
        path = out / f"part-{k:05d}.npz"
        np.savez(path, **arrays)
        paths.append(str(path))
    return paths


def read_part(path: str | Path) -> dict[str, Any]:
    """A part written by :func:`detect_job`, as the store's detection columns."""
    import numpy as np

    with np.load(path, allow_pickle=False) as z:
        return {k: (z[k].astype(object) if z[k].dtype.kind == "U" else z[k]) for k in z.files}


def spill_dir_of(store: Path, flight_id: str, model: str) -> Path:
    """Where the detection job of ``(flight_id, model)`` writes its parts: beside the
    store, in a folder named by a digest of the pair (any flight id is a safe name)."""
    import hashlib

    key = hashlib.sha256(f"{flight_id}\0{model}".encode()).hexdigest()[:16]
    return store.parent / f".{store.name}.spill" / key


def _sim_world(seed: int) -> Any:
    from skyquery.sim import World, WorldParams

    return World(WorldParams(seed=seed))


# ----------------------------------------------------------------------- the stages


def detect_models_of(
    project: Project | None, aliases: Mapping[str, str], registered: Mapping[str, Path]
) -> tuple[str, ...]:
    """The registered models the programs name (after ``aliases``), in first-use order.

    Raises
    ------
    NotFoundError
        A program names a model that is neither registered nor ``'groundtruth'``.
    """
    if project is None:
        return ()
    plan = plan_project(project)
    out: list[str] = []
    for node in plan.nodes:
        if node.op != "ObjectDetection":
            continue
        name = str(node.params.model)
        model = aliases.get(name, name)
        if model == GROUNDTRUTH:
            continue
        if model not in registered:
            known = ", ".join(sorted(registered)) or "none"
            raise NotFoundError(
                f"expected model {model!r} (named by ObjectDetection) registered in the "
                f"store, found none (registered: {known}); register one with skyquery detect "
                f"register, or map it with --model {name}=groundtruth"
            )
        if model not in out:
            out.append(model)
    return tuple(out)


def process_flights(
    dirs: Sequence[Path],
    store: Path,
    *,
    params: ProcessParams | None = None,
    project: Project | None = None,
    out: Path | None = None,
    run_params: RunParams | None = None,
    groundtruth: GroundTruthParams | None = None,
    executor: Executor | None = None,
    progress: StageProgress | None = None,
) -> ProcessReport:
    """Take each flight directory through every stage (see the module's docstring).

    Parameters
    ----------
    dirs
        Flight directories, in the order their alignments chain (per region).
    store
        The project store (created when missing).
    project, out, run_params, groundtruth
        The programs to update, their outputs folder, and how (``skyquery run``'s
        settings); without a project, the engine stage is skipped.
    executor
        Where the alignments and detections run (in process by default).
    """
    params = params or ProcessParams()
    executor = executor or InProcess()
    tick = progress or (lambda stage, k, n: None)
    if project is not None and out is None:
        raise ParamError("expected --out for the programs' outputs, got none")
    check_store_path(store)
    outcomes = [FlightOutcome(Path(d)) for d in dirs]
    with Catalog.open(store) as cat:
        models = detect_models_of(project, params.models, registered_models(cat))
        _ingest(cat, outcomes, tick, one_region=project is not None)
        _align_and_detect(cat, store, outcomes, params, models, executor, tick)
        marks = done(cat)
        stored = [r.id for r in cat.list_flights()]
    report = ProcessReport(outcomes, models)
    if project is None:
        return report
    from skyquery.pipeline.context import run_store

    # Every stored flight whose stages are all done (this run's and earlier runs').
    ready = [
        f
        for f in stored
        if any(s == "align" and fid == f for fid, s, _ in marks)
        and all((f, "detect", m) in marks for m in models)
    ]
    assert out is not None
    tick("engine", 0, len(ready))
    frames, new, total = run_store(
        project,
        store,
        out,
        run_params or RunParams(models=dict(params.models)),
        groundtruth or GroundTruthParams(),
        lambda k, n: tick("engine", k, n),
        only=set(ready),
    )
    report.engine_new, report.engine_total, report.outputs = new, total, frames
    for o in outcomes:
        if o.ok and o.flight_id in ready:
            o.stages["engine"] = "done"
    return report


def _ingest(
    cat: Catalog, outcomes: list[FlightOutcome], tick: StageProgress, *, one_region: bool
) -> None:
    """Ingest each flight (or find it stored); a flight of another region is refused."""
    stored = cat.list_flights()
    region = stored[0].region if stored else None
    tick("ingest", 0, len(outcomes))
    for k, o in enumerate(outcomes):
        try:
            fd = read_flight_dir(o.path)
            o.flight_id, o.region = fd.flight.id, fd.flight.region.name
            if one_region and region is not None and o.region != region:
                raise ParamError(
                    f"expected a flight of region {region!r} (the store's), got {o.region!r}"
                )
            res = ingest_flight_dir(cat, o.path)
            o.stages["ingest"] = "done" if res.status == "stored" else "already"
            region = region or o.region
        except SkyQueryError as e:
            o.error = f"{o.path}: {e}"
        tick("ingest", k + 1, len(outcomes))


def _align_and_detect(
    cat: Catalog,
    store: Path,
    outcomes: list[FlightOutcome],
    params: ProcessParams,
    models: tuple[str, ...],
    executor: Executor,
    tick: StageProgress,
) -> None:
    """Align every ingested flight (a chain per region), detecting each once aligned.

    Detection jobs write their parts beside ``store`` (:func:`spill_dir_of`); each job's
    folder is removed once its parts are committed or have failed."""
    marks = done(cat)
    model_dirs = registered_models(cat)
    live = [o for o in outcomes if o.ok and o.flight_id is not None]
    aligned = {fid for fid, s, _ in marks if s == "align"}
    chained = params.method in ("fast", "fast-no-flow")
    n_align = len(live)
    n_detect = len(live) * len(models)
    tick("align", 0, n_align)
    tick("detect", 0, n_detect)
    counts = {"align": 0, "detect": 0}
    detections: list[tuple[FlightOutcome, str, Path, Future]] = []

    def step(stage: str, total: int) -> None:
        counts[stage] += 1
        tick(stage, counts[stage], total)

    def start_detection(o: FlightOutcome, frames: FramesTable | None) -> None:
        for m in models:
            if (o.flight_id, "detect", m) in marks:
                o.stages["detect"] = o.stages.get("detect", "already")
                step("detect", n_detect)
                continue
            table = frames if frames is not None else cat.get_frames(str(o.flight_id))
            spill = spill_dir_of(store, str(o.flight_id), m)
            fut = executor.submit(detect_job, str(o.path.resolve()), table,
                                  str(model_dirs[m]), params.detect_batch,
                                  params.detect_sample_fps, params.min_scores.get(m),
                                  str(spill))  # fmt: skip
            detections.append((o, m, spill, fut))

    # Alignments: a chain per region for the fast methods (each flight against the map
    # of the ones before it), all at once otherwise; the store is written in flight order.
    pending: list[tuple[FlightOutcome, Future | None]] = []
    for o in live:
        if o.flight_id in aligned:
            o.stages["align"] = "already"
            step("align", n_align)
            start_detection(o, None)
            continue
        if chained:
            pending.append((o, None))  # submitted when its region's map is ready
        else:
            job = (str(o.path.resolve()), params.method, params.scale, params.align_sample_fps)
            pending.append((o, executor.submit(align_job, *job, None)))
    for o, submitted in pending:
        try:
            fut = submitted
            if fut is None:
                groups = load_groups(cat, str(o.region))
                fut = executor.submit(align_job, str(o.path.resolve()), params.method,
                                      params.scale, params.align_sample_fps, groups)  # fmt: skip
            table, after = fut.result()
            commit_alignment(cat, str(o.flight_id), params.method, table, str(o.region), after)
            o.stages["align"] = "done"
            start_detection(o, table)
        except SkyQueryError as e:
            o.error = f"{o.path}: alignment: {e}"
        step("align", n_align)
    for o, m, spill, fut in detections:
        try:
            paths = fut.result()
            if o.ok:
                parts = (read_part(p) for p in paths)
                commit_detection_parts(cat, str(o.flight_id), m, parts)
                o.stages["detect"] = "done"
        except SkyQueryError as e:
            o.error = o.error or f"{o.path}: detection ({m}): {e}"
        finally:
            shutil.rmtree(spill, ignore_errors=True)
            with contextlib.suppress(OSError):  # the shared folder, once empty
                spill.parent.rmdir()
        step("detect", n_detect)
