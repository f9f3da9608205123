"""``skyquery ingest`` (store a flight) and ``skyquery export`` (write rows as GeoJSON/...)."""

from __future__ import annotations

from pathlib import Path

import typer

from skyquery.cli.progress import progress_bar
from skyquery.errors import ParamError

#: Where ``--store`` points when it is not given.
DEFAULT_STORE = "skyquery.duckdb"


def register(app: typer.Typer) -> None:
    """Add the ``ingest`` and ``export`` commands to ``app``."""

    @app.command("ingest")
    def ingest(
        source: Path = typer.Argument(
            ..., help="A flight directory, or a video file (or frames folder) with --telemetry."
        ),
        store: Path = typer.Option(
            Path(DEFAULT_STORE), "--store", help="The DuckDB catalog (created when missing)."
        ),
        telemetry: Path | None = typer.Option(
            None, "--telemetry", help="Telemetry file (SRT/CSV/GPX) for a bare video."
        ),
        flight_id: str | None = typer.Option(
            None, "--flight-id", help="Flight id for a bare video (default: the file stem)."
        ),
        drone: str | None = typer.Option(None, "--drone", help="Drone name for a bare video."),
        fov: float | None = typer.Option(
            None, "--fov", help="Horizontal field of view in degrees for a bare video (63)."
        ),
        region: str | None = typer.Option(
            None, "--region", help="Region name for a bare video (default: the flight id)."
        ),
        anchor_lon: float | None = typer.Option(
            None, "--anchor-lon", help="Region anchor longitude (default: first telemetry fix)."
        ),
        anchor_lat: float | None = typer.Option(
            None, "--anchor-lat", help="Region anchor latitude (default: first telemetry fix)."
        ),
        start: str | None = typer.Option(
            None,
            "--start",
            "--start-t",
            help=(
                "When frame 0 was recorded, for a bare video: ISO 8601 (2023-05-21T14:30:15Z; "
                "no zone means UTC) or Unix seconds. Default: the telemetry's own dates, else "
                "the video's creation time, else a date in the file names."
            ),
        ),
        telemetry_offset_s: float | None = typer.Option(
            None, "--telemetry-offset-s", help="Seconds added to telemetry times (video clock)."
        ),
        fps: float | None = typer.Option(
            None, "--fps", help="Frame rate of a frames folder given with --telemetry."
        ),
        tolerance_s: float = typer.Option(
            1.0, "--tolerance-s", help="How far the video may run past the telemetry's ends."
        ),
    ) -> None:
        """Store a flight: its record, its telemetry (in the region frame) and video metadata.

        Ingest is idempotent by flight id: the same content twice is stored once
        ("already stored"); other content under a stored id is an error. A failed
        or interrupted ingest leaves the store unchanged. The store defaults to
        ./skyquery.duckdb. A flight directory's layers/ (PNG + world file) are
        kept for its region. Telemetry without dates and no --start, creation
        time or dated file name is stored on a relative clock, with a warning.

        Example:

          skyquery ingest flights/f001 --store project.duckdb

          skyquery ingest DJI_0001.MP4 --telemetry DJI_0001.SRT --drone mavic --fov 77
        """
        from skyquery.cli.telemetry import telemetry_warnings
        from skyquery.geo.camera import DEFAULT_FOV_X_DEG
        from skyquery.store.catalog import Catalog, check_store_path
        from skyquery.store.ingest import (
            IngestParams,
            commit_ingest,
            prepare_flight_dir,
            prepare_video,
        )

        bare = {
            "--flight-id": flight_id,
            "--drone": drone,
            "--fov": fov,
            "--region": region,
            "--anchor-lon": anchor_lon,
            "--anchor-lat": anchor_lat,
            "--start": start,
            "--telemetry-offset-s": telemetry_offset_s,
            "--fps": fps,
        }
        given = [name for name, value in bare.items() if value is not None]
        if telemetry is None and given:
            raise ParamError(
                f"expected {given[0]} only with --telemetry (a bare video), got it with "
                f"the flight directory {source}"
            )
        params = IngestParams(coverage_tolerance_s=tolerance_s)
        # Every input check runs before the store is opened, so bad input
        # never creates, locks or changes a store.
        check_store_path(store)
        bar = progress_bar()
        with telemetry_warnings(), bar:
            task = bar.add_task("ingest", total=4)

            def step(what: str) -> None:
                bar.update(task, advance=1, description=what)

            if telemetry is None:
                prepared = prepare_flight_dir(source, params, progress=step)
            else:
                prepared = prepare_video(
                    source,
                    telemetry,
                    flight_id=flight_id,
                    drone=drone or "",
                    fov_x_deg=DEFAULT_FOV_X_DEG if fov is None else fov,
                    region_name=region,
                    anchor_lonlat=_anchor(anchor_lon, anchor_lat),
                    start=start,
                    telemetry_offset_s=telemetry_offset_s or 0.0,
                    fps=fps,
                    params=params,
                    progress=step,
                )
            with Catalog.open(store) as cat:
                result = commit_ingest(cat, prepared, progress=step)
            bar.update(task, completed=4, description="done")
        m = result.media
        if result.status == "already stored":
            typer.echo(f"flight {result.flight_id} already stored in {store}")
        else:
            layers = f", {len(prepared.layers)} layers" if prepared.layers else ""
            typer.echo(
                f"stored flight {result.flight_id} in {store}: {result.telemetry_rows} telemetry "
                f"rows, {m.kind} {m.width_px}x{m.height_px} px, {m.frame_count} frames at "
                f"{m.fps:g} fps ({m.duration_s:g} s){layers}"
            )

    @app.command("export")
    def export(
        table: str = typer.Option(..., "--table", help="telemetry, frames or detections."),
        out: Path = typer.Option(..., "--out", help="The file to write (a new file)."),
        fmt: str = typer.Option("geojson", "--format", help="geojson, geoparquet or csv."),
        flight: str | None = typer.Option(None, "--flight", help="One flight id (default: all)."),
        store: Path = typer.Option(Path(DEFAULT_STORE), "--store", help="The DuckDB catalog."),
        track: bool = typer.Option(
            False, "--track", help="Telemetry as one line per flight instead of points."
        ),
        overwrite: bool = typer.Option(
            False, "--overwrite", help="Replace the file at --out when it exists."
        ),
    ) -> None:
        """Write stored rows in WGS84 lon/lat as GeoJSON, GeoParquet or CSV.

        --out names a new file (missing folders above it are created); an
        existing file is replaced only with --overwrite, and a failed export
        leaves nothing behind.

        Example:

          skyquery export --store project.duckdb --table frames --flight f001 --out frames.geojson
        """
        from skyquery.store.catalog import Catalog
        from skyquery.store.export import export_table

        with Catalog.open(store, read_only=True) as cat:
            n = export_table(
                cat, table, out, fmt, flight_id=flight, track=track, overwrite=overwrite
            )
        typer.echo(f"wrote {n} {table} rows to {out}")


def _anchor(lon: float | None, lat: float | None) -> tuple[float, float] | None:
    if (lon is None) != (lat is None):
        raise ParamError(
            "expected both --anchor-lon and --anchor-lat or neither, got only "
            + ("--anchor-lon" if lon is not None else "--anchor-lat")
        )
    if lon is None or lat is None:
        return None
    return (lon, lat)
