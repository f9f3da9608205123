"""``skyquery demo``: simulate a flight over the procedural city, ingest it, and draw it.

The demo grows with each issue into the closed sensing loop with the web UI; today it runs the
sensing half (simulate, ingest, align, summarise) and says so.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table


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
        minutes: float = typer.Option(2.0, "--minutes", help="Flight length in minutes."),
        fps: float = typer.Option(10.0, "--fps", help="Video frame rate."),
        scale: float = typer.Option(
            0.5, "--scale", help="Camera scale of the paper's 1920x1080 (0.5 = 960x540)."
        ),
        seed: int = typer.Option(0, "--seed", help="Seed of sensors, agents and camera."),
        altitude: float = typer.Option(60.0, "--altitude", help="Flight height in metres."),
    ) -> None:
        """Simulate a flight over the procedural city, ingest it, print a summary, draw PNGs.

        The closed loop (detection, the program's priorities routed into flights by the
        fleet controller, the web UI) joins this demo with later issues; routing runs
        today as `skyquery route` and `skyquery schedule-sim`.

        Example:

          skyquery demo --out demo-out --minutes 2
        """
        from skyquery.cli.progress import progress_bar
        from skyquery.pipeline.demo import DemoParams, check_out_dir, run_demo

        params = DemoParams(
            minutes=minutes, fps=fps, camera_scale=scale, seed=seed, altitude_m=altitude
        )
        check_out_dir(out)  # before the bar: a refused --out is one error line
        with progress_bar() as bar:
            task = bar.add_task("simulating", total=None)

            def tick(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)

            s = run_demo(out, params, on_frame=tick)

        console = Console()
        table = Table(title=f"SkyQuery demo: {s.flight_id}", show_header=False)
        table.add_row("frames (video)", f"{s.n_frames}")
        table.add_row("telemetry rows (10 Hz)", f"{s.n_telemetry}")
        for cls, n in s.objects_per_class.items():
            table.add_row(f"ground-truth {cls} rows", f"{n}")
        table.add_row("parked-car intervals", f"{s.n_parked_intervals}")
        table.add_row("jaywalking events", f"{s.n_jaywalks}")
        table.add_row(
            "GPS error vs true track",
            f"median {s.gps_error_median_m:.2f} m, p90 {s.gps_error_p90_m:.2f} m",
        )
        table.add_row(
            "frame alignment vs true pose",
            f"fast median {s.align_fast_median_m:.2f} m, p90 {s.align_fast_p90_m:.2f} m "
            f"({s.n_frames_ok} of {s.n_frames} frames ok); "
            f"direct median {s.align_direct_median_m:.2f} m",
        )
        table.add_row("store rows", ", ".join(f"{k} {v}" for k, v in s.store_rows.items()))
        table.add_row("flight directory", str(s.out_dir / "flight"))
        table.add_row("store", str(s.out_dir / "skyquery.duckdb"))
        table.add_row("map", str(s.map_png))
        table.add_row(f"frame {s.frame_idx} with boxes", str(s.frame_png))
        console.print(table)
        console.print(
            "Not yet in the demo: detection, the analytics program, the fleet controller and "
            "the web UI (they arrive with their issues). Routing runs today: skyquery route, "
            "skyquery schedule-sim."
        )
