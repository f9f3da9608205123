"""``skyquery demo``: the closed loop over the procedural city, headless; a summary and PNGs.

Three simulated drones fly the parking program's priorities for a few rounds (the web UI
joins with ``skyquery serve``; ``DEMO_HEADLESS=1`` keeps the demo headless).
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console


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
        rounds: int = typer.Option(3, "--rounds", help="Rounds of the loop (1-100)."),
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
        """Run the closed loop headless: survey, priorities, routes, flights, repeat.

        Three simulated drones over MAVLink fly the parking program
        (examples/programs/parking.sky) over the procedural city on an accelerated
        clock: the first round surveys the city, each later round flies where the
        priorities are, and every landed flight updates the store and the program's
        dataframes. Then a summary (flights, frames, detections, spots F1 against the
        simulator's truth, the top priorities, wall time) and PNGs of the matrices on
        the map. Detections are the simulator's true objects with noise unless --video.

        Example:

          skyquery demo --out demo-out --rounds 3
        """
        from rich.progress import TaskID

        from skyquery.cli.loop import summary_table
        from skyquery.cli.progress import progress_bar
        from skyquery.pipeline.demo import DemoParams, check_out_dir, run_demo

        params = DemoParams(minutes=minutes, fps=fps, camera_scale=scale, seed=seed,
                            altitude_m=altitude, rounds=rounds, drones=drones,
                            speedup=speedup, video=video, dwell_s=dwell)  # fmt: skip
        params.loop()  # the loop's own checks, before anything is written
        check_out_dir(out)  # before the bar: a refused --out is one error line
        bar = progress_bar()
        tasks: dict[str, TaskID] = {}

        def tick(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=None)
            bar.update(tasks[stage], completed=done, total=total or None)

        with bar:
            s = run_demo(out, params, on_progress=tick)
        console = Console()
        console.print(summary_table(s.loop, title=f"SkyQuery demo: {s.loop.rounds} rounds"))
        for name, path in s.maps.items():
            console.print(f"map of {name}: {path}")
        console.print(f"wall time {s.wall_s:.0f} s; store {s.out_dir / 'skyquery.duckdb'}")
