"""The demo's detectors, trained once and cached by a key of their inputs (``make models``).

:func:`demo_models` simulates a training flight over the demo's world (one minute), aligns
it once, and trains one change-aware model per class (:data:`DEMO_TRAIN_S` each) into
``OUT/<cls>-<key>/``. The key hashes everything that decides the result (the world file's
bytes, the flight's seed, minutes and camera scale, the training parameters and the model
format version), so a second call with the same inputs returns the cached directories at
once, and a changed input trains anew.

Usage::

    python -c "from skyquery.detect.demo import demo_models; print(demo_models('models'))"
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path

from skyquery.detect.registry import FORMAT_VERSION, ModelDirError, read_model_info
from skyquery.detect.train import TrainParams, flight_poses, flight_samples, train

#: Where the demo's world and survey route are, inside the repository.
_ROOT = Path(__file__).resolve().parents[3]
DEMO_WORLD = _ROOT / "examples" / "worlds" / "city_small.json"
DEMO_ROUTE = _ROOT / "examples" / "worlds" / "routes" / "survey_200m.json"
DEMO_CLASSES = ("pedestrian", "car")
#: The demo's training flight, minutes (at 5 frames/s, 960 x 540).
DEMO_MINUTES = 1.0
#: Training time per class, seconds: ``make models`` (simulate, align, two classes) fits
#: in 3 minutes on the 2-core machine.
DEMO_TRAIN_S = 40.0


def demo_params() -> dict[str, TrainParams]:
    """The demo models' training parameters, per class."""
    return {
        c: TrainParams(cls=c, epochs=20, max_frames=60, time_limit_s=DEMO_TRAIN_S, threads=1)
        for c in DEMO_CLASSES
    }


def demo_key(world: Path, route: Path, seed: int, minutes: float, scale: float,
             params: dict[str, TrainParams]) -> str:  # fmt: skip
    """The cache key of the demo models' inputs (12 hex digits)."""
    h = hashlib.sha256()
    h.update(world.read_bytes())
    h.update(route.read_bytes())
    desc = {"seed": seed, "minutes": minutes, "scale": scale, "format": FORMAT_VERSION,
            "params": {k: repr(v) for k, v in sorted(params.items())}}  # fmt: skip
    h.update(json.dumps(desc, sort_keys=True).encode())
    return h.hexdigest()[:12]


def demo_models(
    out: str | Path,
    *,
    world: Path = DEMO_WORLD,
    route: Path = DEMO_ROUTE,
    seed: int = 1,
    minutes: float = DEMO_MINUTES,
    scale: float = 0.5,
    on_epoch: Callable[[int, float, float], None] | None = None,
) -> dict[str, Path]:
    """Train (or find cached) the demo's pedestrian and car models; their directories by class."""
    from skyquery.sim.simulate import SimulateParams, simulate

    params = demo_params()
    key = demo_key(Path(world), Path(route), seed, minutes, scale, params)
    base = Path(out)
    dirs = {c: base / f"{c}-{key}" for c in DEMO_CLASSES}
    todo = [c for c, d in dirs.items() if not _usable(d)]
    if not todo:
        return dirs
    flight = base / f"flight-{key}"
    if not (flight / "flight.json").is_file():
        sim = SimulateParams(
            world=Path(world), route=str(route), out=flight, minutes=minutes, seed=seed,
            scale=scale, fps=5.0,
        )  # fmt: skip
        simulate(sim)
    H_of = flight_poses(flight, "fast")  # aligned once, for every class
    for c in todo:
        samples = flight_samples(flight, params[c], H_of=H_of)
        train(samples, params[c], dirs[c], on_epoch=on_epoch)
    return dirs


def _usable(d: Path) -> bool:
    try:
        read_model_info(d)
    except ModelDirError:
        return False
    return True
