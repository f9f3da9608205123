"""``skyquery align``: align a flight's frames (fast method or a baseline) into the store."""

from __future__ import annotations

import csv
import math
from collections import Counter
from pathlib import Path

import typer

from skyquery.cli.progress import progress_bar
from skyquery.errors import ParamError

METHODS = ("fast", "fast-no-flow", "direct", "ortho-sift")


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

        Example:

          skyquery align flights/f001 --method fast --scale 0.25 --out out/f001-align

          skyquery align --photos data/toledo_photos --out out/toledo-align
        """
        if not (math.isfinite(scale) and 0 < scale <= 2):
            raise ParamError(f"expected --scale in (0, 2], got {scale:g}")
        if sample_fps is not None and not (math.isfinite(sample_fps) and sample_fps > 0):
            raise ParamError(f"expected --sample-fps > 0 (frames per second), got {sample_fps:g}")
        if photos is not None:
            _align_photos(photos, out, scale)
            return
        if flight_dir is None:
            raise ParamError("align expects a FLIGHT_DIR or --photos DIR, got neither")
        from skyquery.align import AlignParams, fixes_for_frames, frames_to_columns
        from skyquery.align.metrics import read_true_poses, truth_error
        from skyquery.flight import read_flight_dir
        from skyquery.flight.video import open_frames

        if method not in METHODS:
            raise ParamError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
        params = AlignParams(scale=scale, use_flow=method != "fast-no-flow")
        out_dir = out or Path(f"{Path(flight_dir).resolve().name}-align")
        _check_out_dir(out_dir, flight_dir)
        fd = read_flight_dir(flight_dir)
        flight = fd.flight
        media = fd.video_path or fd.frames_dir
        if media is None:
            raise ParamError(f"flight {flight_dir} has no video or frames/ to align")
        gt = fd.groundtruth_dir
        truth = read_true_poses(gt) if gt is not None else None
        tel = fd.telemetry.shifted(flight.telemetry_offset_s)
        cat = None
        if store is not None:
            from skyquery.store import Catalog, ingest_flight_dir

            cat = Catalog.open(store)
            if not cat.has_flight(flight.id):
                ingest_flight_dir(cat, flight_dir)
        try:
            aligner = _make(method, flight, fd, params, cat)
            frames = []
            with open_frames(media, fps=flight.fps or None) as src, progress_bar() as bar:
                info = src.info
                step = 1 if sample_fps is None else max(info.fps / sample_fps, 1.0)
                task = bar.add_task(f"align ({method})", total=int(info.frame_count / step))
                for fr in src.iter_frames(sample_fps=sample_fps):
                    t = flight.start_t + fr.t_s
                    fix = fixes_for_frames(tel, flight.region, [t])[0]
                    frames.append(aligner.push(fr.frame_idx, t, fr.image, fix))
                    bar.advance(task)
            aligner.close()
            cols = frames_to_columns(frames, flight.camera)
            dest = out_dir / "frames.csv"
            _write_csv(dest, cols)
            if cat is not None:
                cat.put_frames(flight.id, cols)
                if hasattr(aligner, "groups"):
                    from skyquery.store.groups import save_groups

                    save_groups(cat, flight.region.name, aligner.groups.to_columns())
        finally:
            if cat is not None:
                cat.close()
        reasons = Counter(f.reason for f in frames)
        ok = sum(1 for f in frames if f.reason == "ok")
        typer.echo(f"{len(frames)} frames aligned with {method}; {ok} ok; wrote {dest}")
        for r, n in reasons.most_common(5):
            typer.echo(f"  {n:6d}  {r}")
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


def _make(method, flight, fd, params, cat):
    from skyquery.align import DirectGeoRef, FastAligner, GlobalGroups

    if method == "direct":
        return DirectGeoRef(flight.camera, params)
    if method == "ortho-sift":
        return _ortho(flight, fd, params)
    groups = None
    if cat is not None:
        from skyquery.store.groups import load_groups

        cols = load_groups(cat, flight.region.name)
        groups = GlobalGroups.from_columns(cols) if cols is not None else None
    return FastAligner(flight.camera, params, groups)


def _ortho(flight, fd, params):
    import numpy as np

    from skyquery.align import OrthoimageSIFT
    from skyquery.align.ortho import orthoimage
    from skyquery.sim import World, WorldParams

    sim = dict(flight.extra).get("simulator")
    if not isinstance(sim, dict) or "world_seed" not in sim:
        raise ParamError(
            f"ortho-sift needs a simulated flight (flight.json extra.simulator.world_seed), "
            f"found none in {fd.root}"
        )
    world = World(WorldParams(seed=int(sim["world_seed"])))
    r = world.region
    if (
        abs(r.anchor_lon - flight.region.anchor_lon) > 1e-9
        or abs(r.anchor_lat - flight.region.anchor_lat) > 1e-9
    ):
        raise ParamError(
            f"ortho-sift: the flight's region anchor differs from world seed "
            f"{sim['world_seed']}'s default anchor in {fd.root}"
        )
    x, y = flight.region.to_local(fd.telemetry.lon, fd.telemetry.lat)
    m = 60.0
    bounds = (
        float(np.min(x)) - m,
        float(np.min(y)) - m,
        float(np.max(x)) + m,
        float(np.max(y)) + m,
    )
    gsd = 60.0 / flight.camera.fx / params.scale
    img, H = orthoimage(world, bounds, gsd)
    return OrthoimageSIFT(flight.camera, img, H, params)


def _write_csv(path: Path, cols: dict) -> None:
    from skyquery.align.types import footprint_wkt

    path.parent.mkdir(parents=True, exist_ok=True)
    H = cols["H_img_to_world"].reshape(-1, 9)
    header = [
        "frame_idx", "t", "x_m", "y_m", "h_m", "yaw_rad", *(f"H{i}" for i in range(9)),
        "align_quality", "align_reason", "method", "footprint_wkt",
    ]  # fmt: skip
    # Written under a temporary name and renamed: a failure never leaves half a file.
    tmp = path.with_name(f".{path.name}.partial")
    try:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(header)
            for k in range(len(cols["frame_idx"])):
                w.writerow(
                    [
                        int(cols["frame_idx"][k]),
                        f"{cols['t'][k]:.6f}",
                        *(f"{cols[c][k]:.4f}" for c in ("x_m", "y_m", "h_m")),
                        f"{cols['yaw_rad'][k]:.6f}",
                        *(f"{v:.9g}" for v in H[k]),
                        f"{cols['align_quality'][k]:.3f}",
                        cols["align_reason"][k],
                        cols["method"][k],
                        footprint_wkt(cols["footprint"][k]),
                    ]
                )
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _align_photos(photos: Path, out: Path | None, scale: float) -> None:
    from skyquery.align.mosaic import write_photo_outputs
    from skyquery.align.photos import PhotoAlignParams, align_loaded, load_photos, match_pairs

    params = PhotoAlignParams(scale=scale)
    dest = out or Path(f"{photos.resolve().name.removesuffix('_photos')}-align")
    _check_out_dir(dest, None)
    ps = load_photos(photos, params)  # before the bar: a bad folder is one error line
    with progress_bar() as bar:
        task = bar.add_task("align photos", total=3)
        pairs = match_pairs(ps, params)
        if not pairs:  # every pose would be the telemetry's, every error NaN
            raise ParamError(
                f"expected overlapping photos in {photos}, got no matched pair among "
                f"{len(ps)} photos"
            )
        bar.advance(task)
        al = align_loaded(ps, pairs, params)
        bar.advance(task)
        rep = write_photo_outputs(al, dest)
        bar.advance(task)
    typer.echo(f"{len(ps)} photos, {len(pairs)} overlapping pairs; wrote {dest}/frames.csv")
    typer.echo("consistency (same feature in two photos, world distance):")
    typer.echo(f"  {'method':<18} {'median_m':>9} {'p90_m':>9} {'matches':>8}")
    for name, c in rep["consistency"].items():
        typer.echo(f"  {name:<18} {c['median_m']:9.2f} {c['p90_m']:9.2f} {c['n']:8d}")
