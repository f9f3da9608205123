"""``skyquery serve``: the web UI and the REST + WebSocket API over one store."""

from __future__ import annotations

from pathlib import Path

import typer

from skyquery.errors import ParamError

#: Where ``--store`` points when it is not given (as ``ingest`` and ``run``).
DEFAULT_STORE = "skyquery.duckdb"


def register(app: typer.Typer) -> None:
    """Add the ``serve`` command to ``app``."""

    @app.command("serve")
    def serve(
        store: Path = typer.Option(
            Path(DEFAULT_STORE), "--store", help="The DuckDB store (created when missing)."
        ),
        host: str = typer.Option(
            "127.0.0.1", "--host", help="Address to bind (local only by default)."
        ),
        port: int = typer.Option(8080, "--port", help="TCP port (1..65535)."),
        data: Path | None = typer.Option(
            None, "--data", help="The server's folder (default: <store stem>-server/ beside it)."
        ),
        max_upload_mb: float = typer.Option(
            2048.0, "--max-upload-mb", help="The largest upload accepted, MiB."
        ),
    ) -> None:
        """Serve the web UI, the API (docs/api.md) and the map tiles over one store.

        The server owns the store while it runs (DuckDB allows one writing process): use
        the API to upload flights and run programs. Every mutating request needs the
        token, sent as 'Authorization: Bearer TOKEN'; it is $SKYQUERY_TOKEN when set,
        else a new one, printed at start. Reads need no token. Stop with Ctrl-C.

        Example:

          skyquery serve --store project.duckdb --port 8080

          SKYQUERY_TOKEN=my-secret-token skyquery serve --host 0.0.0.0
        """
        import uvicorn

        from skyquery.server.app import create_app
        from skyquery.server.auth import resolve_token
        from skyquery.store.catalog import check_store_path

        if not 1 <= port <= 65535:
            raise ParamError(f"expected --port in 1..65535, got {port}")
        if not max_upload_mb > 0:
            raise ParamError(f"expected --max-upload-mb > 0, got {max_upload_mb}")
        if not host.strip():
            raise ParamError(f"expected --host to name an address, got {host!r}")
        check_store_path(store)
        token, generated = resolve_token()
        app = create_app(
            store, token=token, data_dir=data, max_upload_bytes=int(max_upload_mb * 1024**2)
        )
        url = f"http://{host}:{port}/"
        typer.echo(f"serving {store} on {url}", err=True)
        if generated:
            typer.echo(f"token: {token}", err=True)
            # The UI reads #token= from the fragment, which the browser never sends.
            typer.echo(f"open {url}#token={token}", err=True)
        else:
            typer.echo("token: from $SKYQUERY_TOKEN", err=True)
        try:
            uvicorn.run(app, host=host, port=port, log_level="warning")
        finally:
            app.state.server.close()
