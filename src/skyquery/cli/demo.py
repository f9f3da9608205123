"""``skyquery demo``: the closed loop over the procedural city, with the web UI or headless.

By default the web UI is served on http://127.0.0.1:8080 while three simulated drones fly
the parking program's priorities, until Ctrl-C (:mod:`skyquery.server.demo`). With
``--headless`` or ``DEMO_HEADLESS=1`` it runs a fixed number of rounds, prints a summary,
draws PNGs and exits 0 (:mod:`skyquery.pipeline.demo`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from rich.console import Console

from skyquery.errors import ParamError

if TYPE_CHECKING:
    from skyquery.pipeline.demo import DemoParams


def register(app: typer.Typer) -> None:
    """Add the ``demo`` command to ``app``."""

    @app.command("demo")
    def demo(
        out: Path = typer.Option(
            Path("demo-out"),
            "--out",
            help="Folder to write: new, empty, or a previous demo output (its entries are "
            "replaced; other files stay).",
        ),
        rounds: int | None = typer.Option(
            None,
            "--rounds",
            help="Rounds of the loop (1-100), then stop; default: 3 headless, until Ctrl-C "
            "when served.",
        ),
        headless: bool = typer.Option(
            False,
            "--headless/--serve",
            envvar="DEMO_HEADLESS",
            help="No web UI: fixed rounds, a summary, PNGs, exit 0 (also DEMO_HEADLESS=1).",
        ),
        host: str = typer.Option("127.0.0.1", "--host", help="Address the UI is served on."),
        port: int = typer.Option(8080, "--port", help="TCP port of the UI (1..65535)."),
        drones: int = typer.Option(3, "--drones", help="Simulated drones."),
        minutes: float = typer.Option(
            8.0, "--minutes", help="Longest route per drone per round, in minutes."
        ),
        dwell: float = typer.Option(
            125.0, "--dwell-s", help="Hover over each cell, seconds (parked: > 120 s)."
        ),
        speedup: float = typer.Option(20.0, "--speedup", help="Simulated s per wall s."),
        video: bool = typer.Option(
            False,
            "--video/--no-video",
            help="Render video and detect on it (slow on 2 cores; default: noisy truth).",
        ),
        fps: float = typer.Option(5.0, "--fps", help="Video frame rate (with --video)."),
        scale: float = typer.Option(
            0.5, "--scale", help="Camera scale of the paper's 1920x1080 (0.5 = 960x540)."
        ),
        seed: int = typer.Option(0, "--seed", help="Seed of the city's agents and sensors."),
        altitude: float = typer.Option(40.0, "--altitude", help="Flight height in metres."),
    ) -> None:
        """Run the closed loop and serve the web UI on it, or run it headless.

        Three simulated drones over MAVLink fly the parking program
        (examples/programs/parking.sky) over the procedural city on an accelerated
        clock: the first round surveys the city, each later round flies where the
        priorities are, and every landed flight updates the store and the program's
        dataframes. Detections are the simulator's true objects with noise unless --video.

        Served (the default): the UI on http://127.0.0.1:8080 shows the drones moving,
        the flights as they land, the dataframes' new rows and each round as a job; the
        address and the token are printed; it runs until Ctrl-C (the round in flight
        finishes, the store is closed, exit 0), or with --rounds N until N rounds are
        flown. Headless (--headless or DEMO_HEADLESS=1): a fixed number of rounds, then
        a summary (flights, frames, detections, spots F1 against the simulator's truth,
        the top priorities, wall time) and PNGs of the matrices on the map, exit 0.

        Example:

          skyquery demo --out demo-out

          DEMO_HEADLESS=1 skyquery demo --out demo-out --rounds 3
        """
        from skyquery.cli.loop import summary_table
        from skyquery.pipeline.demo import DemoParams, check_out_dir

        if rounds is None and headless:
            rounds = 3
        params = DemoParams(minutes=minutes, fps=fps, camera_scale=scale, seed=seed,
                            altitude_m=altitude, rounds=rounds, drones=drones,
                            speedup=speedup, video=video, dwell_s=dwell)  # fmt: skip
        params.loop()  # the loop's own checks, before anything is written
        check_out_dir(out)  # before the bar: a refused --out is one error line
        console = Console()
        if headless:
            s = _headless(out, params)
            console.print(summary_table(s.loop, title=f"SkyQuery demo: {s.loop.rounds} rounds"))
            maps, wall = s.maps, f"wall time {s.wall_s:.0f} s; "
        else:
            served = _served(out, params, host, port)
            if served.loop is not None:
                console.print(summary_table(served.loop, title=f"SkyQuery demo: "
                                            f"{served.loop.rounds} rounds"))  # fmt: skip
            if served.error is not None:
                console.print(f"the loop stopped early: {served.error}")
            maps, wall = served.maps, ""
        for name, path in maps.items():
            console.print(f"map of {name}: {path}")
        console.print(f"{wall}store {out / 'skyquery.duckdb'}")


def _headless(out: Path, params: DemoParams) -> Any:
    """The headless demo under a progress bar; its summary."""
    from skyquery.cli.progress import progress_bar, stage_ticker
    from skyquery.pipeline.demo import run_demo

    bar = progress_bar()
    tick = stage_ticker(bar)

    with bar:
        return run_demo(out, params, on_progress=tick)


def _served(out: Path, params: DemoParams, host: str, port: int) -> Any:
    """The served demo: prints the address and the token, runs until Ctrl-C."""
    from skyquery.server.auth import resolve_token
    from skyquery.server.demo import check_port_free, serve_demo

    if not host.strip():
        raise ParamError(f"expected --host to name an address, got {host!r}")
    check_port_free(host, port)
    token, generated = resolve_token()
    url = f"http://{host}:{port}/"
    typer.echo(f"SkyQuery demo: the web UI on {url}", err=True)
    if generated:
        typer.echo(f"token: {token}", err=True)
        typer.echo(f"open {url}#token={token}", err=True)
    else:
        typer.echo("token: from $SKYQUERY_TOKEN", err=True)
    return serve_demo(out, params, token=token, host=host, port=port,
                      on_line=lambda line: typer.echo(line, err=True))  # fmt: skip
