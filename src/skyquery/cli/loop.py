"""``skyquery loop``: the closed loop (priorities → routes → fleet → process), unattended."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.console import Console
from rich.table import Table

from skyquery.cli.ingest import DEFAULT_STORE

if TYPE_CHECKING:
    from skyquery.pipeline.loop import LoopSummary


def summary_table(s: LoopSummary, title: str = "SkyQuery closed loop") -> Table:
    """The loop's summary as a table (also the demo's)."""
    table = Table(title=title, show_header=False)
    table.add_row("rounds", f"{s.rounds}")
    table.add_row("flights processed", f"{s.flights}")
    table.add_row("frames", f"{s.frames}")
    table.add_row("detections (cars)", f"{s.detections}")
    table.add_row(
        "simulated time (this run)",
        f"{s.sim_s / 3600.0:.2f} h in {s.wall_s:.0f} s wall ({s.speed:.1f}x real time)",
    )
    table.add_row("missions failed", "; ".join(s.failed_missions) or "none")
    for k, c in enumerate(s.top_cells):
        table.add_row(
            "top priorities" if k == 0 else "",
            f"cell {c['cell']} at ({c['x_m']:.0f}, {c['y_m']:.0f}) m: {c['priority']:.3g}",
        )
    table.add_row(
        "spots F1 vs the simulator",
        "n/a (no spots yet)" if s.spots_f1 is None else f"{s.spots_f1:.2f}",
    )
    table.add_row("rows", ", ".join(f"{k} {v}" for k, v in s.rows.items()))
    table.add_row("folder", str(s.out))
    return table


def register(app: typer.Typer) -> None:
    """Add the ``loop`` command to ``app``."""

    @app.command("loop")
    def loop(
        store: Path = typer.Option(
            Path(DEFAULT_STORE), "--store", help="The project store (created when missing)."
        ),
        out: Path = typer.Option(
            Path("loop-out"),
            "--out",
            help="The loop's folder: new, empty, or a loop's folder to resume.",
        ),
        drones: int = typer.Option(3, "--drones", help="Simulated drones (1-16)."),
        rounds: int | None = typer.Option(None, "--rounds", help="Stop after N rounds."),
        sim_hours: float | None = typer.Option(
            None, "--sim-hours", help="Stop after H hours of simulated time."
        ),
        speedup: float = typer.Option(20.0, "--speedup", help="Simulated seconds per wall second."),
        video: bool = typer.Option(
            False,
            "--video/--no-video",
            help="Render video and detect with a registered model (else noisy ground truth).",
        ),
        model: list[str] = typer.Option(
            [], "--model", help="NAME=MODEL (repeatable); default car_model=groundtruth."
        ),
        program: Path | None = typer.Option(
            None, "--program", help="The program (.sky); default examples/programs/parking.sky."
        ),
        max_route_s: float = typer.Option(
            600.0, "--max-route-s", help="The longest route, pad to pad, in seconds."
        ),
        fps: float = typer.Option(5.0, "--fps", help="Video frame rate (with --video)."),
        seed: int = typer.Option(0, "--seed", help="Seed of the city and its agents."),
        dwell_s: float = typer.Option(
            0.0, "--dwell-s", help="Hover over each cell, in seconds (125+ to see cars park)."
        ),
        telemetry_hz: float | None = typer.Option(
            None,
            "--telemetry-hz",
            help="The vehicles' position/attitude stream rate (default 10 Hz); 2 lets a "
            "loaded machine keep a high --speedup.",
        ),
    ) -> None:
        """Fly simulated drones where the program's priorities are, process what they
        film, and repeat.

        Each round reads the priority dataframe of the program's last update (the first
        round surveys the city), routes the idle drones (PyVRP), flies every route at
        once over MAVLink to simulated vehicles on an accelerated clock (they take off
        from and land on their pads, and charge there), then processes the landed
        flights into the store and the program's outputs (DIR/outputs). Stop it with
        --rounds or --sim-hours; run it again with the same --store and --out to resume
        (no lost or duplicated rows).

        Example:

          skyquery loop --store city.duckdb --out loop-out --drones 3 --rounds 4

          skyquery loop --store city.duckdb --out loop-out --sim-hours 6 --speedup 40

          skyquery loop --out loop-day --sim-hours 24 --dwell-s 150 --telemetry-hz 2

          skyquery loop --store city.duckdb --out loop-v --video --model car_model=cars-v1
        """
        from skyquery.cli.progress import progress_bar, stage_ticker
        from skyquery.engine.context import parse_model_aliases
        from skyquery.engine.ops.detection import GROUNDTRUTH
        from skyquery.pipeline.loop import LoopParams, check_loop_out, run_loop

        aliases = parse_model_aliases(model) or {"car_model": GROUNDTRUTH}
        params = LoopParams(drones=drones, rounds=rounds, sim_hours=sim_hours, speedup=speedup,
                            video=video, models=aliases, world_seed=seed, agents_seed=seed,
                            max_route_s=max_route_s, fps=fps, dwell_s=dwell_s,
                            telemetry_hz=telemetry_hz)  # fmt: skip
        check_loop_out(out)
        bar = progress_bar()
        tick = stage_ticker(bar)

        with bar:
            s = run_loop(store, out, params, program=program, progress=tick)
        Console().print(summary_table(s))
