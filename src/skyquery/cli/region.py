"""``skyquery region``: a region's settings in the store (its default reference orthophoto)."""

from __future__ import annotations

from pathlib import Path

import typer

from skyquery.cli.progress import progress_bar


def register(app: typer.Typer) -> None:
    """Add the ``region`` command group to ``app``."""
    grp = typer.Typer(
        help="A region's settings in the store: its reference orthophoto.\n\n"
        "Example:\n\n  skyquery region set-reference city odm_orthophoto.tif --store city.duckdb",
        no_args_is_help=True,
    )
    app.add_typer(grp, name="region")

    @grp.command("set-reference")
    def set_reference(
        region: str = typer.Argument(..., help="A region of the store (its flights' region)."),
        ortho: Path = typer.Argument(..., help="A GeoTIFF with a CRS (any CRS, any resolution)."),
        store: Path = typer.Option(..., "--store", help="The project's DuckDB catalog."),
    ) -> None:
        """Make ORTHO the region's reference: align then anchors its flights to it.

        The file is read into the region's frame and its SIFT features are extracted
        now, once, and cached in the store (by the file's hash); a reference that does
        not project into the region is refused.

        Example:

          skyquery region set-reference city odm_orthophoto.tif --store city.duckdb
        """
        from skyquery.store import Catalog
        from skyquery.store.catalog import check_store_path
        from skyquery.store.references import file_features, set_region_reference

        check_store_path(store, must_exist=True)
        with Catalog.open(store) as cat:
            reg = cat.get_region(region)
            with progress_bar() as bar:
                bar.add_task("reference features", total=None)
                got = file_features(cat, reg, ortho)
            ref = set_region_reference(cat, region, ortho)
        f = got.features
        x0, y0, x1, y1 = f.bounds_m
        how = "cached" if got.cached else f"extracted in {f.extract_s:.1f} s"
        typer.echo(
            f"region {region}: reference {ref.path} (sha256 {ref.sha256[:12]}), "
            f"{len(f)} features at {f.resolution_m:.3g} m/px ({how}), covering "
            f"x {x0:.0f}..{x1:.0f} m, y {y0:.0f}..{y1:.0f} m of the region frame"
        )

    @grp.command("show")
    def show(
        region: str = typer.Argument(..., help="A region of the store."),
        store: Path = typer.Option(..., "--store", help="The project's DuckDB catalog."),
    ) -> None:
        """Print a region's anchor, its flights and its reference.

        Example:

          skyquery region show city --store city.duckdb
        """
        from skyquery.store import Catalog
        from skyquery.store.catalog import check_store_path
        from skyquery.store.references import load_features, region_reference

        check_store_path(store, must_exist=True)
        with Catalog.open(store) as cat:
            reg = cat.get_region(region)
            n_flights = sum(1 for f in cat.list_flights() if f.region == region)
            ref = region_reference(cat, region)
            feats = load_features(cat, region, ref.sha256) if ref is not None else None
        typer.echo(f"region {region}: anchor {reg.anchor_lon:.7f}, {reg.anchor_lat:.7f}")
        typer.echo(f"  flights: {n_flights}")
        if ref is None:
            typer.echo("  reference: none (set one with skyquery region set-reference)")
            return
        state = "" if ref.path.is_file() else " (MISSING: the file is gone)"
        typer.echo(f"  reference: {ref.path}{state}")
        typer.echo(f"  sha256: {ref.sha256}")
        if feats is not None:
            typer.echo(
                f"  features: {len(feats)} at {feats.resolution_m:.3g} m/px "
                f"(extracted once in {feats.extract_s:.1f} s)"
            )
