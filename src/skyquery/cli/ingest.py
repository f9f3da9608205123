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
        drone: str = typer.Option("", "--drone", help="Drone name for a bare video."),
        fov: float = typer.Option(
            63.0, "--fov", help="Horizontal field of view in degrees for a bare video."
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
        start_t: float | None = typer.Option(
            None, "--start-t", help="Unix time of frame 0 (default: first telemetry sample)."
        ),
        telemetry_offset_s: float = typer.Option(
            0.0, "--telemetry-offset-s", help="Seconds added to telemetry times (video clock)."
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
        ./skyquery.duckdb.

        Example:

          skyquery ingest flights/f001 --store project.duckdb

          skyquery ingest DJI_0001.MP4 --telemetry DJI_0001.SRT --drone mavic --fov 77
        """
        from skyquery.store.catalog import Catalog
        from skyquery.store.ingest import (
            IngestParams,
            commit_ingest,
            flight_from_video,
            prepare_flight,
            prepare_flight_dir,
        )

        params = IngestParams(coverage_tolerance_s=tolerance_s)
        bar = progress_bar()
        with bar:
            task = bar.add_task("ingest", total=4)

            def step(what: str) -> None:
                bar.update(task, advance=1, description=what)

            # Every input check runs before the store is opened, so bad input
            # never creates, locks or changes a store.
            if telemetry is None:
                prepared = prepare_flight_dir(source, params, progress=step)
            else:
                from skyquery.flight.telemetry import read_telemetry

                step("reading telemetry")
                tel = read_telemetry(telemetry)
                flight = flight_from_video(
                    source,
                    tel,
                    flight_id=flight_id,
                    drone=drone,
                    fov_x_deg=fov,
                    region_name=region,
                    anchor_lonlat=_anchor(anchor_lon, anchor_lat),
                    start_t=start_t,
                    telemetry_offset_s=telemetry_offset_s,
                    fps=fps,
                )
                prepared = prepare_flight(
                    flight, tel, source, telemetry_path=telemetry, params=params, progress=step
                )
            with Catalog.open(store) as cat:
                result = commit_ingest(cat, prepared, progress=step)
            bar.update(task, completed=4, description="done")
        m = result.media
        if result.status == "already stored":
            typer.echo(f"flight {result.flight_id} already stored in {store}")
        else:
            typer.echo(
                f"stored flight {result.flight_id} in {store}: {result.telemetry_rows} telemetry "
                f"rows, {m.kind} {m.width_px}x{m.height_px} px, {m.frame_count} frames at "
                f"{m.fps:g} fps ({m.duration_s:g} s)"
            )

    @app.command("export")
    def export(
        table: str = typer.Option(..., "--table", help="telemetry, frames or detections."),
        out: Path = typer.Option(..., "--out", help="The file to write."),
        fmt: str = typer.Option("geojson", "--format", help="geojson, geoparquet or csv."),
        flight: str | None = typer.Option(None, "--flight", help="One flight id (default: all)."),
        store: Path = typer.Option(Path(DEFAULT_STORE), "--store", help="The DuckDB catalog."),
        track: bool = typer.Option(
            False, "--track", help="Telemetry as one line per flight instead of points."
        ),
    ) -> None:
        """Write stored rows in WGS84 lon/lat as GeoJSON, GeoParquet or CSV.

        Example:

          skyquery export --store project.duckdb --table frames --flight f001 \\
            --format geojson --out frames.geojson
        """
        from skyquery.store.catalog import Catalog
        from skyquery.store.export import export_table

        with Catalog.open(store, read_only=True) as cat:
            n = export_table(cat, table, out, fmt, flight_id=flight, track=track)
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
