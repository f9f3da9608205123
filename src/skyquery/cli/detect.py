"""``skyquery detect train|import|register|run|image``: train, bring, name, run, try models."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import typer

from skyquery.cli.progress import progress_bar
from skyquery.errors import ParamError

#: Frames between two writes of ``detect run`` into the store (all in one transaction);
#: ``detect.infer.PART_FRAMES``, not imported here so that the CLI starts without OpenCV.
WRITE_EVERY_FRAMES = 256


def register(app: typer.Typer) -> None:
    """Add the ``detect`` command group to ``app``."""
    grp = typer.Typer(
        help="Change-aware object detection: train, register, run and try models.\n\n"
        "Example:\n\n  skyquery detect train --class car --flights flights/f1 --out models/car",
        no_args_is_help=True,
    )
    app.add_typer(grp, name="detect")

    @grp.command("train")
    def train_cmd(
        cls: str = typer.Option(..., "--class", help="Class to detect: pedestrian, car, ..."),
        flights: list[Path] = typer.Option(
            ..., "--flights", help="Flight directories to train on (repeatable)."
        ),
        out: Path = typer.Option(..., "--out", help="Model directory to write."),
        annotations: list[Path] = typer.Option(
            [],
            "--annotations",
            help="COCO JSON or a CSV of centres (frame_idx,x_px,y_px,cls), one per flight in "
            "order; default: the simulator's groundtruth/objects.csv.",
        ),
        poses: str = typer.Option(
            "fast", "--poses", help="Warp with poses from: fast (alignment), direct, truth."
        ),
        single_frame: bool = typer.Option(
            False, "--single-frame", help="Train the single-frame ablation (I_j alone)."
        ),
        m_per_px: float | None = typer.Option(
            None, "--m-per-px", help="Processing resolution (default per class)."
        ),
        size_m: float | None = typer.Option(
            None, "--size-m", help="Object box side, metres (default per class)."
        ),
        epochs: int = typer.Option(30, "--epochs", help="Most epochs (early stopping)."),
        seed: int = typer.Option(0, "--seed", help="Seed: the same inputs give the same model."),
        time_limit: float = typer.Option(
            1200.0, "--time-limit", help="Stop training after this many seconds."
        ),
    ) -> None:
        """Train a detector on flights; prints the validation AP of each epoch.

        Example:

          skyquery detect train --class pedestrian --flights flights/f1 flights/f2 --out models/ped
        """
        from skyquery.detect.data import Annotations, read_annotations
        from skyquery.detect.train import TrainParams, flight_samples, train

        if annotations and len(annotations) != len(flights):
            raise ParamError(
                f"expected one --annotations file per flight ({len(flights)}), "
                f"got {len(annotations)}"
            )
        params = TrainParams(
            cls=cls, m_per_px=m_per_px, size_m=size_m, single_frame=single_frame,
            epochs=epochs, seed=seed, time_limit_s=time_limit,
        )  # fmt: skip
        anns: list[Annotations | None] = [read_annotations(a) for a in annotations] or [None] * len(
            flights
        )
        samples = []
        with progress_bar() as bar:
            task = bar.add_task("stacking flights", total=len(flights))
            for f, a in zip(flights, anns, strict=True):
                samples += flight_samples(f, params, poses=poses, annotations=a)
                bar.advance(task)
            ep = bar.add_task("training", total=params.epochs)

            def on_epoch(e: int, loss: float, ap: float) -> None:
                bar.update(ep, completed=e + 1, description=f"training (val AP {ap:.3f})")
                typer.echo(f"epoch {e + 1}: loss {loss:.3f}, validation AP {ap:.3f}")

            res = train(samples, params, out, on_epoch=on_epoch)
        typer.echo(
            f"wrote {res.model_dir}: best validation AP {res.best_ap:.3f} at epoch "
            f"{res.best_epoch + 1}, {res.seconds:.0f} s"
        )

    @grp.command("register")
    def register_cmd(
        name: str = typer.Argument(..., help="The name programs use: ObjectDetection(V, 'NAME')."),
        model_dir: Path = typer.Argument(..., help="A model directory (detect train --out)."),
        store: Path = typer.Option(..., "--store", help="The project's DuckDB catalog."),
    ) -> None:
        """Record NAME → MODEL_DIR in the store (the directory is checked first).

        Example:

          skyquery detect register car_model models/car --store project.duckdb
        """
        from skyquery.detect.registry import read_model_info
        from skyquery.store import Catalog
        from skyquery.store.models import register_model

        if not name.isidentifier():
            raise ParamError(
                f"expected a model NAME like car_model (letters, digits, _), got {name!r}"
            )
        info = read_model_info(model_dir)
        with Catalog.open(store) as cat:
            register_model(cat, name, model_dir, info.cls)
        typer.echo(f"registered {name} = {model_dir.resolve()} ({info.kind}, {info.cls})")

    @grp.command("import")
    def import_cmd(
        model_file: Path = typer.Argument(..., help="An ONNX model or Ultralytics .pt weights."),
        out: Path = typer.Option(..., "--out", help="The model directory to write."),
        cls: str = typer.Option(..., "--class", help="The class it detects (car, pedestrian)."),
        size_m: float = typer.Option(..., "--size-m", help="Box side of one object, metres."),
        m_per_px: float = typer.Option(
            ...,
            "--m-per-px",
            help="The ground resolution the model expects (frames are rescaled to it).",
        ),
        source_class: str | None = typer.Option(
            None,
            "--source-class",
            help="Ultralytics: the model's own name for the class "
            "(default: the COCO name, person for pedestrian).",
        ),
    ) -> None:
        """Bring your own detector: make a model directory of an ONNX model (per-cell scores,
        see docs/detect.md) or of Ultralytics YOLO weights (needs the ultralytics package).

        Examples:

          skyquery detect import mine.onnx --out models/mine --class car --size-m 4.5 --m-per-px 0.2

          skyquery detect import yolov8n.pt --out models/yolo --class pedestrian --size-m 0.6 --m-per-px 0.05
        """  # noqa: E501
        from skyquery.detect.baselines import import_onnx, import_ultralytics

        if not (math.isfinite(size_m) and size_m > 0):
            raise ParamError(f"expected --size-m > 0 (metres), got {size_m:g}")
        if not (math.isfinite(m_per_px) and m_per_px > 0):
            raise ParamError(f"expected --m-per-px > 0 (metres per pixel), got {m_per_px:g}")
        suffix = model_file.suffix.lower()
        if suffix == ".onnx":
            import_onnx(model_file, out, cls=cls, size_m=(size_m, size_m), m_per_px=m_per_px)
        elif suffix == ".pt":
            import_ultralytics(
                model_file, out, cls=cls, size_m=(size_m, size_m), m_per_px=m_per_px,
                source_class=source_class,
            )  # fmt: skip
        else:
            raise ParamError(
                f"expected an .onnx model or Ultralytics .pt weights, got {model_file.name!r}"
            )
        typer.echo(f"wrote {out} ({'onnx' if suffix == '.onnx' else 'ultralytics'}, {cls})")

    @grp.command("run")
    def run_cmd(
        flight: str = typer.Argument(..., help="A flight id in the store (aligned first)."),
        model: str = typer.Option(..., "--model", help="A registered model name."),
        store: Path = typer.Option(..., "--store", help="The project's DuckDB catalog."),
        batch: int = typer.Option(8, "--batch", help="Frames per inference batch."),
        threads: int = typer.Option(2, "--threads", help="CPU threads for the network."),
        min_score: float = typer.Option(
            0.05, "--min-score", help="Lowest peak score kept (rows below it are not stored)."
        ),
    ) -> None:
        """Detect objects in every aligned frame of a flight; writes the detections table.

        Detections stream into the store every WRITE_EVERY_FRAMES frames, inside one
        transaction: memory stays bounded on any flight, and a run that fails or is
        stopped leaves the model's earlier rows as they were.

        Example:

          skyquery detect run sim-4cff3496d0 --model car_model --store project.duckdb
        """
        from skyquery.detect.infer import PeakParams, iter_detect_parts, load_detector
        from skyquery.flight import read_flight_dir
        from skyquery.pipeline.context import flight_dir
        from skyquery.store import Catalog
        from skyquery.store.models import model_dir

        if batch < 1 or threads < 1:
            raise ParamError(f"expected --batch and --threads >= 1, got {batch} and {threads}")
        if not 0 <= min_score < 1:
            raise ParamError(f"expected --min-score in [0, 1), got {min_score:g}")
        with Catalog.open(store) as cat:
            det = load_detector(
                model_dir(cat, model), threads=threads, peaks=PeakParams(min_score=min_score)
            )
            det.name = model
            frames = cat.get_frames(flight)
            if len(frames) == 0:
                raise ParamError(
                    f"expected aligned frames of flight {flight!r} in {store}, found none "
                    f"(run skyquery align FLIGHT_DIR --store {store} first)"
                )
            d = flight_dir(cat, flight)
            if d is None:
                raise ParamError(f"expected the video of flight {flight!r}, the store has none")
            fd = read_flight_dir(d)
            n_rows = 0
            with progress_bar() as bar, cat.transaction() as cur:
                task = bar.add_task(f"detect ({model})", total=len(frames))
                parts = iter_detect_parts(fd, frames, det, batch_size=batch,
                                          part_frames=WRITE_EVERY_FRAMES,
                                          on_frame=lambda n: bar.advance(task, n))  # fmt: skip
                for k, cols in enumerate(parts):
                    cat.put_detections(flight, cols, model=model, replace=k == 0, cur=cur)
                    n_rows += len(cols["score"])
        typer.echo(f"{n_rows} detections of {det.info.cls} in {len(frames)} frames")

    @grp.command("image")
    def image_cmd(
        picture: Path = typer.Argument(..., help="An image file (JPEG, PNG, ...)."),
        model: str = typer.Option(..., "--model", help="A model directory or registered name."),
        m_per_px: float = typer.Option(..., "--m-per-px", help="The picture's metres per pixel."),
        store: Path | None = typer.Option(None, "--store", help="Catalog to resolve a name."),
        min_score: float = typer.Option(0.3, "--min-score", help="Lowest score printed."),
    ) -> None:
        """Run a model single-frame on one picture; prints x_px,y_px,score, best first.

        Example:

          skyquery detect image lot.jpg --model models/car --m-per-px 0.045
        """
        import cv2

        from skyquery.detect.infer import PeakParams, detect_image, load_detector

        if not (math.isfinite(m_per_px) and m_per_px > 0):
            raise ParamError(f"expected --m-per-px > 0 (metres per pixel), got {m_per_px:g}")
        if not 0 <= min_score < 1:
            raise ParamError(f"expected --min-score in [0, 1), got {min_score:g}")
        if not picture.is_file():
            raise ParamError(f"expected an image file at {picture}, got a missing path")
        img = cv2.imread(str(picture), cv2.IMREAD_COLOR)
        if img is None:
            raise ParamError(f"expected an image OpenCV can read at {picture}, got another file")
        det = load_detector(_model_path(model, store), peaks=PeakParams(min_score=min_score))
        x, y, s = detect_image(det, np.asarray(img, np.uint8), m_per_px)
        typer.echo("x_px,y_px,score")
        for a, b, c in zip(x, y, s, strict=True):
            typer.echo(f"{a:.1f},{b:.1f},{c:.3f}")


def _model_path(model: str, store: Path | None) -> Path:
    """A model directory, or the directory a registered name means."""
    p = Path(model)
    if p.is_dir() or store is None:
        return p
    from skyquery.store import Catalog
    from skyquery.store.models import model_dir

    with Catalog.open(store, read_only=True) as cat:
        return model_dir(cat, model)
