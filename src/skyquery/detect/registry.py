"""Model directories: the one reader and writer of a trained detector on disk.

A model directory holds::

    model.json     format_version, kind, cls, size_m, spacing_m, m_per_px, cell_px, the
                   stack's dt_s and long_gap_s, the network's width, the training metrics
    weights.pt     the network's state dict (kinds "change-aware" and "single-frame")
    model.onnx     a user's own network (kind "onnx", see :mod:`skyquery.detect.baselines`)
    yolo.pt        a user's Ultralytics weights (kind "ultralytics"; run only where the
                   ultralytics package is installed, never a dependency of SkyQuery)

Kind "background" (classical background subtraction) has no weights. :func:`read_model_dir`
checks everything and raises :class:`ModelDirError` with one line naming the directory and
what was wrong: missing, not a model directory, another format version, a corrupt file.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from skyquery.errors import SkyQueryError

#: The version of the model directory layout this code reads and writes (2: the network
#: takes the older frames as differences from I_j, and ``spacing_m`` is recorded).
FORMAT_VERSION = 2
MODEL_JSON = "model.json"
WEIGHTS_PT = "weights.pt"
MODEL_ONNX = "model.onnx"
MODEL_YOLO = "yolo.pt"

#: Detector kinds, and the weights file each one needs (None: none).
KINDS: dict[str, str | None] = {
    "change-aware": WEIGHTS_PT,
    "single-frame": WEIGHTS_PT,
    "background": None,
    "onnx": MODEL_ONNX,
    "ultralytics": MODEL_YOLO,
}


class ModelDirError(SkyQueryError, ValueError):
    """A model directory is missing, corrupt, or from another format version."""


@dataclass(frozen=True)
class ModelInfo:
    """What ``model.json`` says about a detector.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    cls : str
        The object class it detects (``'car'``, ``'pedestrian'``).
    size_m : tuple of float
        The box of one object on the ground, (along image x, along image y), metres.
    m_per_px : float
        The processing resolution: frames are rescaled to this many metres per pixel.
    cell_px : int
        One objectness score per ``cell_px`` x ``cell_px`` pixels.
    in_channels : int
        9 (the change-aware stack) or 3 (the current frame alone).
    width : int
        Channels of the network's hidden layers.
    dt_s, long_gap_s : float
        The stack's recent and long-term frame offsets (seconds).
    spacing_m : float or None
        The closest two objects of the class come, centre to centre (metres): peak
        suppression never reaches that far. None: the smaller side of ``size_m``.
    metrics : dict
        Training metrics (validation AP per epoch, best epoch, seconds).
    source_class : str or None
        A brought-in detector's own name for ``cls`` (``'person'`` in COCO's labels);
        None for ours.
    """

    kind: str
    cls: str
    size_m: tuple[float, float]
    m_per_px: float
    cell_px: int = 4
    in_channels: int = 9
    width: int = 24
    dt_s: float = 0.4
    long_gap_s: float = 20.0
    spacing_m: float | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    source_class: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ModelDirError(f"expected a kind among {sorted(KINDS)}, got {self.kind!r}")
        if not isinstance(self.cls, str) or not self.cls:
            raise ModelDirError(f"expected a non-empty class name, got {self.cls!r}")
        sz = tuple(float(v) for v in self.size_m)
        if len(sz) != 2 or not all(math.isfinite(v) and v > 0 for v in sz):
            raise ModelDirError(f"expected size_m of two positive metres, got {self.size_m!r}")
        object.__setattr__(self, "size_m", sz)
        if not (math.isfinite(self.m_per_px) and 0.005 <= self.m_per_px <= 5.0):
            raise ModelDirError(f"expected m_per_px in [0.005, 5], got {self.m_per_px!r}")
        if self.cell_px not in (1, 2, 4, 8):
            raise ModelDirError(f"expected cell_px of 1, 2, 4 or 8, got {self.cell_px!r}")
        if self.in_channels not in (3, 9):
            raise ModelDirError(f"expected in_channels 3 or 9, got {self.in_channels!r}")
        if not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise ModelDirError(f"expected dt_s > 0 seconds, got {self.dt_s!r}")
        if not (math.isfinite(self.long_gap_s) and self.long_gap_s >= self.dt_s):
            raise ModelDirError(f"expected long_gap_s >= dt_s, got {self.long_gap_s!r}")
        if self.spacing_m is not None and not (
            math.isfinite(self.spacing_m) and self.spacing_m > 0
        ):
            raise ModelDirError(f"expected spacing_m > 0 metres or null, got {self.spacing_m!r}")

    def to_json(self) -> dict[str, Any]:
        """The content of ``model.json``."""
        d = asdict(self)
        d["size_m"] = list(self.size_m)
        return {"format_version": FORMAT_VERSION, **d}


def write_model_dir(
    out: str | Path, info: ModelInfo, weights: dict[str, Any] | None = None
) -> Path:
    """Write ``model.json`` (and ``weights.pt`` from a state dict) into ``out``.

    ``model.json`` is written last, under a temporary name, so a directory is a model
    directory only once everything is in it.
    """
    import torch

    d = Path(out)
    if d.exists() and not d.is_dir():
        raise ModelDirError(f"expected a folder for the model directory, got the file {d}")
    d.mkdir(parents=True, exist_ok=True)
    need = KINDS[info.kind]
    if need == WEIGHTS_PT:
        if weights is None:
            raise ModelDirError(f"a {info.kind} model needs weights, got none")
        torch.save(weights, d / WEIGHTS_PT)
    tmp = d / f".{MODEL_JSON}.partial"
    tmp.write_text(json.dumps(info.to_json(), indent=2, default=float) + "\n")
    os.replace(tmp, d / MODEL_JSON)
    return d


def read_model_info(model_dir: str | Path) -> ModelInfo:
    """``model.json`` of a model directory, checked (weights not read)."""
    d = Path(model_dir)
    if not d.is_dir():
        what = "a file" if d.exists() else "a missing path"
        raise ModelDirError(f"expected a model directory at {d}, got {what}")
    p = d / MODEL_JSON
    if not p.is_file():
        raise ModelDirError(f"expected {MODEL_JSON} in model directory {d}, found none")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ModelDirError(f"expected JSON in {p}, got unreadable content ({e})") from None
    if not isinstance(doc, dict):
        raise ModelDirError(f"expected a JSON object in {p}, got {type(doc).__name__}")
    version = doc.pop("format_version", None)
    if version != FORMAT_VERSION:
        raise ModelDirError(
            f"expected model format version {FORMAT_VERSION} in {p}, got {version!r} "
            "(retrain the model with this version of skyquery)"
        )
    known = set(ModelInfo.__dataclass_fields__)
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ModelDirError(f"expected keys among {sorted(known)} in {p}, got unknown {unknown}")
    try:
        info = ModelInfo(**doc)
    except TypeError as e:
        raise ModelDirError(f"expected a complete model description in {p}: {e}") from None
    need = KINDS[info.kind]
    if need is not None and not (d / need).is_file():
        raise ModelDirError(f"expected {need} in model directory {d}, found none")
    return info


def read_weights(model_dir: str | Path) -> dict[str, Any]:
    """The state dict in ``weights.pt``; a corrupt file raises :class:`ModelDirError`."""
    import torch

    p = Path(model_dir) / WEIGHTS_PT
    try:
        sd = torch.load(p, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ModelDirError(
            f"expected {WEIGHTS_PT} in model directory {p.parent}, found none"
        ) from None
    except Exception as e:  # torch raises many types (pickle, zip, runtime) for a bad file
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ModelDirError(
            f"expected PyTorch weights in {p}, got a corrupt file ({msg})"
        ) from None
    if not isinstance(sd, dict):
        raise ModelDirError(f"expected a state dict in {p}, got {type(sd).__name__}")
    return sd
