"""``skyquery track``: SORT on MOTChallenge detection files."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from skyquery.cli.progress import progress_bar
from skyquery.errors import ParamError


def register(app: typer.Typer) -> None:
    """Add the ``track`` command to ``app``."""

    @app.command("track")
    def track_cmd(
        files: list[Path] = typer.Argument(
            ..., help="MOTChallenge detection files (frame,-1,x,y,w,h,score,...)."
        ),
        mot: bool = typer.Option(
            False, "--mot", help="The inputs are MOTChallenge files (the only format so far)."
        ),
        out: Path | None = typer.Option(
            None, "--out", help="Write DIR/<sequence>.txt per input instead of stdout."
        ),
        max_age: int = typer.Option(1, "--max-age", help="Frames a track survives unmatched."),
        min_hits: int = typer.Option(3, "--min-hits", help="Matches before a track is shown."),
        iou_threshold: float = typer.Option(
            0.3, "--iou-threshold", help="Least IoU of a detection and a track that match."
        ),
    ) -> None:
        """Track objects with SORT; writes frame,id,x,y,w,h,1,-1,-1,-1 rows.

        SORT is Bewley et al. (2016) with its published defaults; the output is the
        published implementation's, with track ids from 1 in every sequence. One file
        goes to stdout; with --out, each file goes to DIR/<sequence>.txt, where the
        sequence is the folder above det/ in the MOTChallenge layout (SEQ/det/det.txt)
        and otherwise the folder holding the file (det/SEQ/det.txt).

        Example:

          skyquery track --mot MOT15/train/TUD-Campus/det/det.txt > TUD-Campus.txt

          skyquery track --mot data/det/*/det.txt --out output/
        """
        from skyquery.engine.track import (
            TrackParams,
            format_mot_tracks,
            read_mot,
            sequence_name,
            track,
        )

        if not mot:
            raise ParamError("expected --mot (MOTChallenge input, the only format so far)")
        params = TrackParams(max_age=max_age, min_hits=min_hits, iou_threshold=iou_threshold)
        if out is None:
            if len(files) != 1:
                raise ParamError(f"expected one detection file without --out DIR, got {len(files)}")
            dets = read_mot(files[0])
            res = track(dets.frame, dets.xyxy, params)
            sys.stdout.write(format_mot_tracks(res.frame, res.ids, res.xyxy))
            sys.stdout.flush()
            return
        names = [sequence_name(f) for f in files]
        seen: dict[str, Path] = {}
        for f, n in zip(files, names, strict=True):
            if n in seen:
                raise ParamError(
                    f"expected one file per sequence, got two named {n!r}: {seen[n]} and {f}"
                )
            seen[n] = f
        if out.exists() and not out.is_dir():
            raise ParamError(f"expected --out to be a folder, found a file at {out}")
        # Read every file first, so that a bad one stops the run before anything is written.
        all_dets = [read_mot(f) for f in files]
        out.mkdir(parents=True, exist_ok=True)
        bar = progress_bar()
        with bar:
            task = bar.add_task("tracking", total=len(files))
            for name, dets in zip(names, all_dets, strict=True):
                res = track(dets.frame, dets.xyxy, params)
                (out / f"{name}.txt").write_text(format_mot_tracks(res.frame, res.ids, res.xyxy))
                bar.update(task, advance=1, description=name)
        typer.echo(f"wrote {len(files)} sequences to {out}", err=True)
