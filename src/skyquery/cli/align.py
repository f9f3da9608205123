"""``skyquery align``: align a flight's frames (fast method or a baseline) into the store."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from skyquery.cli.progress import progress_bar
from skyquery.errors import ParamError

if TYPE_CHECKING:
    from skyquery.align import GlobalGroups
    from skyquery.align.gcp_file import GcpList
    from skyquery.align.reference import ReferenceFeatures
    from skyquery.geo.crs import Region
    from skyquery.sim import World
    from skyquery.store import Catalog


def register(app: typer.Typer) -> None:
    """Add the ``align`` command to ``app``."""

    @app.command("align")
    def align(
        flight_dir: Path | None = typer.Argument(
            None, help="A flight directory (flight.json, video, telemetry)."
        ),
        photos: Path | None = typer.Option(
            None,
            "--photos",
            help="Align a folder of overlapping geotagged nadir photos instead "
            "(writes frames.csv, consistency.json and mosaics to --out, "
            "default ./<folder name without _photos>-align).",
        ),
        method: str = typer.Option(
            "fast", "--method", help="fast, fast-no-flow, direct or ortho-sift."
        ),
        scale: float = typer.Option(
            0.25, "--scale", help="Processing scale of the frames (0 < S <= 2)."
        ),
        store: Path | None = typer.Option(
            None, "--store", help="DuckDB catalog: frames go there; the flight is ingested if new."
        ),
        out: Path | None = typer.Option(
            None,
            "--out",
            help="Folder to write frames.csv into (default: ./<FLIGHT_DIR name>-align); "
            "the flight directory itself is never written.",
        ),
        sample_fps: float | None = typer.Option(
            None, "--sample-fps", help="Align only this many frames per second."
        ),
        reference: Path | None = typer.Option(
            None,
            "--reference",
            help="A reference orthophoto (any GeoTIFF with a CRS): key frames are matched "
            "to it and the fast method anchored to it. Default: the region's reference in "
            "--store (skyquery region set-reference), if any.",
        ),
        gcp: Path | None = typer.Option(
            None,
            "--gcp",
            help="Ground control points in OpenDroneMap's gcp_list.txt format (images "
            "video.mp4:FRAME or frames/NNNNNN.jpg; photo names with --photos).",
        ),
        checkpoints: int = typer.Option(
            0, "--checkpoints", help="With --photos --gcp: hold out this many points as checks."
        ),
    ) -> None:
        """Align every frame of a flight: pose, H_img_to_world, footprint, quality, reason.

        The fast method (the paper's) keeps its global groups per region in the store,
        so a later flight over the same place is aligned against what earlier flights
        saw. ortho-sift needs a simulated flight (its orthoimage is the world's basemap).
        Prints a summary; writes --out/frames.csv and, with --store, the frames table.
        A simulated flight (one with groundtruth/) also gets its error against the true
        poses in the summary: the median and p90, in metres, of each frame's mean ground
        error over a 5 x 5 grid of pixels.

        With --photos DIR, a photo set with EXIF GPS and no heading is aligned: headings
        from the track and the image matches, then a joint refinement of all poses.

        With --reference ORTHO.tif (or a region reference in the store) the fast method
        matches its key frames to the orthophoto and takes its coordinates; the features
        are extracted once per region and cached in --store (that one-time cost is
        printed apart). With --gcp gcp_list.txt the flight is aligned, then every pose
        is adjusted to the control points in a bundle adjustment of its key frames
        (three a second); each point's residual is printed, far-off ones flagged.

        Example:

          skyquery align flights/f001 --method fast --scale 0.25 --out out/f001-align

          skyquery align flights/f001 --reference odm_orthophoto.tif --store city.duckdb

          skyquery align flights/f001 --gcp flights/f001/gcp_list.txt

          skyquery align --photos data/toledo_photos --out out/toledo-align
        """
        if not (math.isfinite(scale) and 0 < scale <= 2):
            raise ParamError(f"expected --scale in (0, 2], got {scale:g}")
        if sample_fps is not None and not (math.isfinite(sample_fps) and sample_fps > 0):
            raise ParamError(f"expected --sample-fps > 0 (frames per second), got {sample_fps:g}")
        if checkpoints < 0:
            raise ParamError(f"expected --checkpoints >= 0, got {checkpoints}")
        if photos is not None:
            if reference is not None:
                raise ParamError("--reference anchors video flights, got it with --photos")
            _align_photos(photos, out, scale, gcp, checkpoints)
            return
        if flight_dir is None:
            raise ParamError("align expects a FLIGHT_DIR or --photos DIR, got neither")
        from skyquery.align.metrics import read_true_poses, truth_error
        from skyquery.align.run import align_flight, align_params
        from skyquery.flight import read_flight_dir

        params = align_params(method, scale)
        out_dir = out or Path(f"{Path(flight_dir).resolve().name}-align")
        _check_out_dir(out_dir, flight_dir)
        fd = read_flight_dir(flight_dir)
        flight = fd.flight
        gt = fd.groundtruth_dir
        truth = read_true_poses(gt) if gt is not None else None
        gcps = _read_gcps(gcp, flight.region) if gcp is not None else None
        cat = None
        if store is not None:
            from skyquery.store import Catalog, ingest_flight_dir

            cat = Catalog.open(store)
            if not cat.has_flight(flight.id):
                ingest_flight_dir(cat, flight_dir)
        try:
            ref_feats = _reference_from(cat, flight.region, reference, method)
            with progress_bar() as bar:
                task = bar.add_task(f"align ({method})", total=None)
                res = align_flight(
                    fd,
                    method,
                    params,
                    global_groups=_groups_from(cat, flight.region.name),
                    world_of_seed=_sim_world,
                    reference=(lambda: ref_feats) if ref_feats is not None else None,
                    gcps=gcps,
                    sample_fps=sample_fps,
                    on_start=lambda n: bar.update(task, total=n),
                    on_frame=lambda _: bar.advance(task),
                )
            frames = res.frames
            dest = out_dir / "frames.csv"
            res.table.write_csv(dest)
            if cat is not None:
                cat.put_frames(flight.id, res.table)
                if res.groups is not None:
                    from skyquery.store.groups import save_groups

                    save_groups(cat, flight.region.name, res.groups.to_columns())
        finally:
            if cat is not None:
                cat.close()
        reasons = Counter(f.reason for f in frames)
        ok = sum(1 for f in frames if f.reason == "ok")
        typer.echo(f"{len(frames)} frames aligned with {method}; {ok} ok; wrote {dest}")
        for r, n in reasons.most_common(5):
            typer.echo(f"  {n:6d}  {r}")
        if res.reference is not None:
            rs = res.reference
            typer.echo(
                f"reference: {int(rs['matched'])} of {int(rs['tried'])} key frames matched "
                f"({rs['match_s']:.2f} s matching)"
            )
        if res.gcp_adjustment is not None:
            ga = res.gcp_adjustment
            typer.echo(
                f"GCP adjustment: {ga.n_adjusted} of {ga.n_keys} key frames adjusted to "
                f"{ga.n_control} control observations ({ga.n_landmarks} landmarks, "
                f"{ga.seconds:.1f} s)"
            )
        if res.gcps is not None:
            _print_gcps(res.gcps)
        if truth is not None:
            typer.echo(str(truth_error(flight.camera, frames, truth)))


def _check_out_dir(out: Path, flight_dir: Path | None) -> None:
    """Refuse an ``--out`` that is a file, lies under a file, or lies in the input flight."""
    for parent in out.absolute().parents:
        if parent.exists() and not parent.is_dir():
            raise ParamError(f"expected a folder for --out, got {out} inside the file {parent}")
    if out.exists() and not out.is_dir():
        raise ParamError(f"expected a folder for --out, got the file {out}")
    if flight_dir is not None and Path(flight_dir).is_dir():
        here, there = Path(flight_dir).resolve(), out.resolve()
        if there == here or here in there.parents:
            raise ParamError(
                f"expected an --out outside the flight directory {flight_dir} (align never "
                f"writes into its input), got {out}"
            )


def _groups_from(cat: Catalog | None, region: str) -> Callable[[], GlobalGroups | None]:
    """The store's global groups of ``region``, read when the fast method asks for them."""

    def load() -> GlobalGroups | None:
        if cat is None:
            return None
        from skyquery.align import GlobalGroups
        from skyquery.store.groups import load_groups

        cols = load_groups(cat, region)
        return GlobalGroups.from_columns(cols) if cols is not None else None

    return load


def _read_gcps(path: Path, region: Region) -> GcpList:
    """The GCP list in the flight's frame; skipped rows are printed with their lines."""
    from skyquery.align.gcp_file import read_gcp_list

    gl = read_gcp_list(path, region)
    for row in gl.skipped:
        typer.echo(f"{path}: skipped {row}", err=True)
    return gl


def _reference_from(
    cat: Catalog | None, region: Region, path: Path | None, method: str
) -> ReferenceFeatures | None:
    """The reference's features (explicit, or the region's default when the method is fast)."""
    if path is None and (cat is None or not method.startswith("fast")):
        return None
    from skyquery.store.references import reference_features

    with progress_bar() as bar:
        bar.add_task("reference features", total=None)
        got = reference_features(cat, region, path)
    if got is None:
        return None
    f = got.features
    how = "cached in the store" if got.cached else "extracted once"
    typer.echo(
        f"reference {got.path}: {len(f)} features at {f.resolution_m:.3g} m/px "
        f"({how}; one-time cost {f.extract_s:.1f} s, not in the alignment's time)"
    )
    return f


def _print_gcps(resid: list[Any]) -> None:
    """Each point's residual under the final poses (metres on the ground)."""
    typer.echo("ground control points (residual under the final poses):")
    typer.echo(f"  {'point':<10} {'kind':<8} {'frames':>6} {'mean_m':>8} {'max_m':>8}")
    for r in resid:
        kind = "check" if r.is_check else "control"
        flag = "  FLAGGED: far off the others" if r.flagged else ""
        typer.echo(f"  {r.label:<10} {kind:<8} {r.n_obs:6d} {r.mean_m:8.3f} {r.max_m:8.3f}{flag}")


def _sim_world(seed: int) -> World:
    """The simulator's world of a seed (ortho-sift's basemap)."""
    from skyquery.sim import World, WorldParams

    return World(WorldParams(seed=seed))


def _align_photos(
    photos: Path, out: Path | None, scale: float, gcp_path: Path | None, checkpoints: int
) -> None:
    from skyquery.align.gcp_report import GCP_REPORT_JSON, read_photo_gcps, write_gcp_report
    from skyquery.align.mosaic import write_photo_outputs
    from skyquery.align.photo_types import PhotoAlignParams
    from skyquery.align.photos import align_loaded, load_photos, match_pairs

    params = PhotoAlignParams(scale=scale)
    dest = out or Path(f"{photos.resolve().name.removesuffix('_photos')}-align")
    _check_out_dir(dest, None)
    ps = load_photos(photos, params)  # before the bar: a bad folder is one error line
    if gcp_path is None and checkpoints:
        raise ParamError(f"--checkpoints needs --gcp, got --checkpoints {checkpoints} alone")
    gcp = read_photo_gcps(gcp_path, ps, checkpoints) if gcp_path is not None else None
    with progress_bar() as bar:
        task = bar.add_task("align photos", total=3)
        pairs = match_pairs(ps, params)
        if not pairs:  # every pose would be the telemetry's, every error NaN
            raise ParamError(
                f"expected overlapping photos in {photos}, got no matched pair among "
                f"{len(ps)} photos"
            )
        bar.advance(task)
        al = align_loaded(ps, pairs, params, gcp=gcp)
        bar.advance(task)
        rep = write_photo_outputs(al, dest)
        bar.advance(task)
    typer.echo(f"{len(ps)} photos, {len(pairs)} overlapping pairs; wrote {dest}/frames.csv")
    typer.echo("consistency (same feature in two photos, world distance):")
    typer.echo(f"  {'method':<18} {'median_m':>9} {'p90_m':>9} {'matches':>8}")
    for name, c in rep["consistency"].items():
        typer.echo(f"  {name:<18} {c['median_m']:9.2f} {c['p90_m']:9.2f} {c['n']:8d}")
    if gcp is not None:
        gr = write_gcp_report(al, dest)
        typer.echo(f"ground control points ({dest / GCP_REPORT_JSON}):")
        for line in gr.table_lines():
            typer.echo(line)
