"""Training a detector: stacks of annotated frames, augmented crops, focal loss, early stop.

:func:`collect` runs each training flight through the same :class:`FrameStacker` that
inference uses (warping with the poses it is given: the alignment's estimate by default,
as at inference) and keeps the stacks of a sample of annotated frames with their object
centres. :func:`train` fits :class:`ChangeAwareNet` on random crops of them:

* augmentation, the same for the three frames of a stack: rotation (any angle), scale
  (0.8 to 1.25), flips, colour (gain and offset per channel), blur and sensor noise, so
  that the network learns shapes and change, not the simulator's textures; and frame
  dropout (an older frame replaced by I_j, :data:`FRAME_DROPOUT`), so that it still finds
  an object whose change the stack does not show;
* CenterNet's focal loss on a Gaussian of each centre, at the cell resolution, leaving
  out the cells of a sample's ignore zones (unlabelled objects, such as the cars baked
  into an orthophoto; validation drops them too);
* validation AP (centre within 1 m) on held-out frames after every epoch; the best epoch's
  weights are kept, and training stops after ``patience`` epochs without improvement.

The learning rate follows a one-cycle schedule (:func:`lr_at`) over the planned steps: all
epochs', or fewer when the pace so far (validation included) says ``time_limit_s`` will
end the run first, so a run the time limit ends is annealed like a full one.

The seed fixes the frame split, the crops, the augmentation and the initial weights, and
the thread count is fixed, so the same inputs give the same weights (while the time limit
does not bind: then the plan depends on the machine's speed).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from skyquery.arrays import BoolArray, Float32Array, FloatArray, Image, IntArray
from skyquery.detect.data import Annotations
from skyquery.detect.evaluate import centre_ap
from skyquery.detect.registry import ModelInfo, write_model_dir
from skyquery.detect.stack import FrameStacker, StackParams
from skyquery.errors import ParamError

#: Default box side (metres) and processing resolution (m/px) of each class.
CLASS_DEFAULTS: dict[str, tuple[float, float]] = {
    "pedestrian": (0.6, 0.1),
    "cyclist": (1.6, 0.1),
    "car": (3.6, 0.2),
}
#: Chance that augmentation replaces each older frame of a stack by I_j (frame dropout).
FRAME_DROPOUT = 0.2
#: How close two objects of a class come, centre to centre (metres): cars parked side by
#: side are a car's width (1.8 to 2 m) apart; peak suppression stays inside it.
CLASS_SPACING_M: dict[str, float] = {"pedestrian": 0.5, "cyclist": 0.8, "car": 1.9}


@dataclass(frozen=True)
class TrainParams:
    """How a detector is trained (every field checked).

    Parameters
    ----------
    cls : str
        The class to detect.
    m_per_px, size_m : float or None
        Processing resolution and box side; None takes :data:`CLASS_DEFAULTS`.
    single_frame : bool
        Train the single-frame ablation (I_j alone) instead of the change-aware stack.
    epochs, steps_per_epoch, batch_size, crop_px : int
        Length of training and size of each step.
    patience : int
        Epochs without a better validation AP before stopping.
    lr : float
        AdamW learning rate.
    width : int
        Hidden channels of the network.
    max_frames : int
        Most annotated frames kept per flight (evenly spaced).
    val_fraction : float
        Share of each flight's kept frames held out for validation (its last frames).
    dt_s, long_gap_s : float
        The stack's frame offsets.
    seed, threads : int
        Reproducibility.
    time_limit_s : float
        Stop after this many seconds of training (the best epoch so far is kept).
    """

    cls: str
    m_per_px: float | None = None
    size_m: float | None = None
    single_frame: bool = False
    epochs: int = 30
    steps_per_epoch: int = 40
    batch_size: int = 12
    crop_px: int = 96
    patience: int = 5
    lr: float = 4e-3
    width: int = 16
    max_frames: int = 80
    val_fraction: float = 0.2
    dt_s: float = 0.4
    long_gap_s: float = 20.0
    seed: int = 0
    threads: int = 2
    time_limit_s: float = 1200.0

    def __post_init__(self) -> None:
        if not isinstance(self.cls, str) or not self.cls:
            raise ParamError(f"expected a class name (--class), got {self.cls!r}")
        if self.m_per_px is None or self.size_m is None:
            if self.cls not in CLASS_DEFAULTS:
                raise ParamError(
                    f"expected --m-per-px and --size-m for class {self.cls!r} (defaults exist "
                    f"for {', '.join(sorted(CLASS_DEFAULTS))}), got none"
                )
            size, res = CLASS_DEFAULTS[self.cls]
            object.__setattr__(self, "m_per_px", self.m_per_px or res)
            object.__setattr__(self, "size_m", self.size_m or size)
        for name, lo in (("m_per_px", 0.005), ("size_m", 0.05), ("lr", 1e-6)):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= lo):
                raise ParamError(f"expected {name} >= {lo}, got {v!r}")
        for name in ("epochs", "steps_per_epoch", "batch_size", "patience", "width", "max_frames"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ParamError(f"expected {name} >= 1, got {getattr(self, name)!r}")
        if self.crop_px < 32 or self.crop_px % 8:
            raise ParamError(f"expected crop_px a multiple of 8, >= 32, got {self.crop_px!r}")
        if not 0.0 < self.val_fraction < 1.0:
            raise ParamError(f"expected val_fraction in (0, 1), got {self.val_fraction!r}")
        if not (math.isfinite(self.time_limit_s) and self.time_limit_s > 0):
            raise ParamError(f"expected time_limit_s > 0, got {self.time_limit_s!r}")

    @property
    def stack_params(self) -> StackParams:
        """The stacks the model sees."""
        assert self.m_per_px is not None  # set in __post_init__
        return StackParams(
            m_per_px=self.m_per_px, dt_s=self.dt_s, long_gap_s=self.long_gap_s,
            in_channels=3 if self.single_frame else 9,
        )  # fmt: skip


@dataclass
class Sample:
    """One annotated frame's stack and its object centres (processing pixels)."""

    image: Image
    centres_px: FloatArray
    flight: str = ""
    frame_idx: int = 0
    #: Ignore zones, (K, 3) ``x_px, y_px, radius_px`` (processing pixels): unlabelled
    #: objects the loss and the validation leave out (cars baked into an orthophoto).
    ignore_px: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))


@dataclass
class TrainResult:
    """What :func:`train` wrote and measured."""

    model_dir: Path
    val_ap: list[float] = field(default_factory=list)
    best_epoch: int = 0
    seconds: float = 0.0

    @property
    def best_ap(self) -> float:
        """The validation AP of the kept weights."""
        return self.val_ap[self.best_epoch] if self.val_ap else float("nan")


def collect(
    frames: Any,
    annotations: Annotations,
    annotated: set[int],
    params: TrainParams,
    flight: str = "",
    ignore_px: Mapping[int, FloatArray] | None = None,
) -> list[Sample]:
    """Stacks of up to ``params.max_frames`` annotated frames of one flight.

    ``frames`` yields ``(frame_idx, t, image, H_img_to_world)`` in order; every frame goes
    through the stacker (so recent and long-term frames are right), and only evenly spaced
    annotated ones are kept. ``ignore_px`` gives a frame's ignore zones, (K, 3)
    ``x_px, y_px, radius_px`` in its full-resolution pixels.
    """
    ann = annotations.of_class(params.cls)
    by_frame = ann.by_frame()
    ordered = sorted(annotated)
    if not ordered:
        return []
    step = max(1, len(ordered) // params.max_frames)
    keep = set(ordered[::step][: params.max_frames])
    st = FrameStacker(params.stack_params)
    out: list[Sample] = []
    for fi, t, img, H in frames:
        s = st.push(fi, t, img, H)
        if s is None or fi not in keep:
            continue
        xy = by_frame.get(fi, np.zeros((0, 2)))
        xy = xy[np.all(np.isfinite(xy), axis=1)] * np.array(s.scale)
        ign = np.asarray((ignore_px or {}).get(fi, np.zeros((0, 3))), np.float64).reshape(-1, 3)
        ign = ign * np.array([s.scale[0], s.scale[1], (s.scale[0] + s.scale[1]) / 2])
        out.append(Sample(s.image, xy, flight, fi, ign))
    return out


def _gaussian_target(centres: FloatArray, h: int, w: int, cell: int, sigma: float) -> Float32Array:
    tgt = np.zeros((h, w), np.float32)
    if len(centres) == 0:
        return tgt
    gy, gx = np.mgrid[0:h, 0:w]
    for cx, cy in centres / cell - 0.5:
        ix, iy = round(cx), round(cy)
        if not (0 <= ix < w and 0 <= iy < h):
            continue
        g = np.exp(-((gx - ix) ** 2 + (gy - iy) ** 2) / (2 * sigma**2)).astype(np.float32)
        np.maximum(tgt, g, out=tgt)
        tgt[iy, ix] = 1.0
    return tgt


def _loss_weight(ignore: FloatArray, h: int, w: int, cell: int) -> Float32Array:
    """1 per cell, 0 for the cells whose centre lies in an ignore zone (``x, y, r`` px)."""
    wt = np.ones((h, w), np.float32)
    if len(ignore) == 0:
        return wt
    gy, gx = np.mgrid[0:h, 0:w]
    for x, y, r in ignore:
        wt[np.hypot((gx + 0.5) * cell - x, (gy + 0.5) * cell - y) <= r] = 0.0
    return wt


def in_zones(xy: FloatArray, zones: FloatArray) -> BoolArray:
    """True for the (N, 2) points inside any (K, 3) ``x, y, r`` zone."""
    if len(zones) == 0 or len(xy) == 0:
        return np.zeros(len(xy), bool)
    d = np.hypot(xy[:, None, 0] - zones[None, :, 0], xy[:, None, 1] - zones[None, :, 1])
    return np.asarray((d <= zones[None, :, 2]).any(axis=1), bool)


def augment(
    sample: Sample, crop: int, rng: np.random.Generator, positive: bool
) -> tuple[Image, FloatArray, FloatArray]:
    """A random augmented crop of a sample, its centres and its ignore zones (see the
    module docstring).

    Only a window around the crop's centre (large enough for any rotation at the largest
    scale) is warped, never the whole stack: a crop costs the same whatever the frame size.
    """
    img = sample.image
    h, w = img.shape[:2]
    if positive and len(sample.centres_px):
        c = sample.centres_px[rng.integers(len(sample.centres_px))] + rng.normal(0, crop / 6, 2)
    else:
        c = np.array([rng.uniform(0, w), rng.uniform(0, h)])
    angle = rng.uniform(0, 360)
    scale = float(np.exp(rng.uniform(np.log(0.8), np.log(1.25))))
    M = np.asarray(cv2.getRotationMatrix2D((float(c[0]), float(c[1])), angle, scale), np.float64)
    M[:, 2] += np.array([crop / 2, crop / 2]) - c
    if rng.random() < 0.5:
        M[0] = -M[0]
        M[0, 2] += crop
    n_frames = img.shape[2] // 3
    # Colour: a gain and offset per colour channel, the same for every frame of the stack,
    # times a small brightness flicker per frame; one multiply-add over the crop.
    gain = np.tile(rng.uniform(0.75, 1.25, 3), n_frames)
    gain *= np.repeat(rng.uniform(0.97, 1.03, n_frames), 3)
    bias = np.tile(rng.uniform(-25, 25, 3), n_frames)
    out: Float32Array = warp_crop(img, M, crop).astype(np.float32)
    # Frame dropout: an older frame replaced by I_j (what the stack holds where a warped
    # frame does not reach, or at a flight's start), so that the network keeps finding
    # objects by their look when the change cue is missing, not by change alone.
    for k in range(1, n_frames):
        if rng.random() < FRAME_DROPOUT:
            out[..., 3 * k : 3 * k + 3] = out[..., 0:3]
    out *= gain.astype(np.float32)
    out += bias.astype(np.float32)
    if rng.random() < 0.4:
        out = np.asarray(cv2.GaussianBlur(out, (0, 0), rng.uniform(0.3, 1.2)), np.float32)
    noise = rng.standard_normal(out.shape, dtype=np.float32)
    noise *= np.float32(rng.uniform(0, 6))
    out += noise
    xy = sample.centres_px
    xy = xy @ M[:, :2].T + M[:, 2] if len(xy) else xy
    ign = sample.ignore_px
    if len(ign):
        ign = np.column_stack([ign[:, :2] @ M[:, :2].T + M[:, 2], ign[:, 2] * scale])
    return np.clip(out, 0, 255).astype(np.uint8), xy, ign


def warp_crop(img: Image, M: FloatArray, crop: int) -> Image:
    """``cv2.warpAffine(img, M, (crop, crop))`` (linear, reflected borders), warping only
    the window of ``img`` the crop draws from.

    The window is the crop's corners mapped back through ``M`` (with a margin of 2 px for
    the interpolation), cut with borders reflected like the warp's own, so the result is
    the full warp's; its cost does not grow with the frame.
    """
    inv = cv2.invertAffineTransform(np.asarray(M, np.float64))
    corners = np.array([[0, 0], [crop, 0], [0, crop], [crop, crop]], np.float64)
    src = corners @ inv[:, :2].T + inv[:, 2]
    x0, y0 = (np.floor(src.min(axis=0)).astype(int) - 2).tolist()
    x1, y1 = (np.ceil(src.max(axis=0)).astype(int) + 3).tolist()
    win = _window(img, x0, y0, x1, y1)
    Mw = np.asarray(M, np.float64).copy()
    Mw[:, 2] += Mw[:, :2] @ np.array([x0, y0], np.float64)
    # All channels in one call: 3x faster than three 3-channel warps. OpenCV's bilinear
    # weights are coarser beyond 4 channels (within 1 DN on average of the exact warp,
    # below the sensor noise augmentation adds).
    out = cv2.warpAffine(np.ascontiguousarray(win), Mw, (crop, crop), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REFLECT101)  # fmt: skip
    return np.asarray(out, np.uint8).reshape(crop, crop, img.shape[2])


def _window(img: Image, x0: int, y0: int, x1: int, y1: int) -> Image:
    """``img[y0:y1, x0:x1]`` where the window may leave the image: reflected there (101)."""
    h, w = img.shape[:2]
    ys = np.arange(y0, y1)
    xs = np.arange(x0, x1)
    if y0 >= 0 and x0 >= 0 and y1 <= h and x1 <= w:
        return img[y0:y1, x0:x1]
    return img[np.ix_(_reflect101(ys, h), _reflect101(xs, w))]


def _reflect101(i: IntArray, n: int) -> IntArray:
    """Indices reflected into [0, n) as OpenCV's BORDER_REFLECT_101 does."""
    if n == 1:
        return np.zeros_like(i)
    period = 2 * n - 2
    j = np.mod(i, period)
    return np.where(j < n, j, period - j)


def lr_at(progress: float, lr: float, warmup: float = 0.15, final_div: float = 1e3) -> float:
    """The learning rate at ``progress`` in [0, 1] of training: a one-cycle schedule.

    A linear warm-up from ``lr / 25`` to ``lr`` over the first ``warmup`` of training, then
    a cosine down to ``lr / final_div`` at its end. ``train`` takes progress over the steps
    it plans, fewer than all epochs' when the time limit will end the run first, so that
    run still ends annealed (a schedule laid out over all epochs would stop it mid-warm-up).

    Examples
    --------
    >>> [round(lr_at(p, 1.0), 4) for p in (0.0, 0.15, 1.0)]
    [0.04, 1.0, 0.001]
    """
    p = min(max(progress, 0.0), 1.0)
    if p < warmup:
        return lr / 25 + (lr - lr / 25) * p / warmup
    q = (p - warmup) / (1 - warmup)
    lo = lr / final_div
    return lo + (lr - lo) * 0.5 * (1 + math.cos(math.pi * q))


def _split(samples: Sequence[Sample], val_fraction: float) -> tuple[list[Sample], list[Sample]]:
    train, val = [], []
    flights = sorted({s.flight for s in samples})
    for f in flights:
        ss = [s for s in samples if s.flight == f]
        n_val = max(1, round(len(ss) * val_fraction)) if len(ss) > 1 else 0
        train += ss[: len(ss) - n_val]
        val += ss[len(ss) - n_val :]
    return train, val


def validation_ap(det: Any, samples: Sequence[Sample], m_per_px: float) -> float:
    """Centre AP (within 1 m) of a detector over full samples."""
    pf, pxy, ps, tf, txy = [], [], [], [], []
    for k, s in enumerate(samples):
        x, y, sc = det.detect_batch(s.image[None])[0]
        keep = ~in_zones(np.column_stack([x, y]), s.ignore_px)
        x, y, sc = x[keep], y[keep], sc[keep]
        pf.append(np.full(len(x), k))
        pxy.append(np.column_stack([x, y]) * m_per_px)
        ps.append(sc)
        c = s.centres_px.reshape(-1, 2)
        c = c[~in_zones(c, s.ignore_px)]
        tf.append(np.full(len(c), k))
        txy.append(c * m_per_px)
    r = centre_ap(
        np.concatenate(pf), np.concatenate(pxy), np.concatenate(ps),
        np.concatenate(tf), np.concatenate(txy),
    )  # fmt: skip
    return 0.0 if math.isnan(r.ap) else r.ap


def train(
    samples: Sequence[Sample],
    params: TrainParams,
    out: str | Path,
    on_epoch: Callable[[int, float, float], None] | None = None,
    val_samples: Sequence[Sample] | None = None,
) -> TrainResult:
    """Fit a detector on ``samples`` and write its model directory to ``out``.

    ``val_samples`` default to the last ``val_fraction`` of each flight's samples.
    ``on_epoch(epoch, mean_loss, val_ap)`` reports progress.
    """
    import torch

    from skyquery.detect.infer import Detector, PeakParams, TorchBackend, net_backend
    from skyquery.detect.model import ChangeAwareNet, focal_loss

    if val_samples is None:
        tr, va = _split(samples, params.val_fraction)
    else:
        tr, va = list(samples), list(val_samples)
    if not tr or not va:
        raise ParamError(
            f"expected annotated frames to train and validate on, got {len(tr)} and {len(va)}"
        )
    if not any(len(s.centres_px) for s in tr):
        raise ParamError(
            f"expected objects of class {params.cls!r} in the training frames, got none"
        )
    torch.manual_seed(params.seed)
    torch.set_num_threads(params.threads)
    rng = np.random.default_rng(params.seed)
    ch = 3 if params.single_frame else 9
    net = ChangeAwareNet(ch, params.width, 4)
    opt = torch.optim.AdamW(net.parameters(), lr=params.lr, weight_decay=1e-4)
    total = params.epochs * params.steps_per_epoch
    assert params.m_per_px is not None and params.size_m is not None
    # The target's Gaussian: a quarter of the class's spacing (cells), so the targets of two
    # objects as close as they come (cars side by side) stay two peaks, not one ridge.
    spacing_m = min(params.size_m, CLASS_SPACING_M.get(params.cls, params.size_m))
    sigma = max(0.7, spacing_m / params.m_per_px / 4 / 4)
    info = ModelInfo(
        kind="single-frame" if params.single_frame else "change-aware", cls=params.cls,
        size_m=(params.size_m, params.size_m), m_per_px=params.m_per_px, cell_px=4,
        in_channels=ch, width=params.width, dt_s=params.dt_s, long_gap_s=params.long_gap_s,
        spacing_m=CLASS_SPACING_M.get(params.cls),
    )  # fmt: skip
    det = Detector(info, TorchBackend(net), PeakParams(min_score=0.02))
    crop, cell = params.crop_px, 4
    has_ignore = any(len(s.ignore_px) for s in tr)
    res = TrainResult(Path(out))
    best_state: dict[str, Any] | None = None
    t0 = time.perf_counter()
    since_best = 0
    step = 0
    planned = total
    lr = params.lr
    for epoch in range(params.epochs):
        net.train()
        losses = []
        for _ in range(params.steps_per_epoch):
            elapsed = time.perf_counter() - t0
            if elapsed >= params.time_limit_s:
                break
            if step >= 10:  # the steps the time limit allows at the pace so far
                planned = min(total, max(step + 1, int(step * params.time_limit_s / elapsed)))
            if step >= planned:
                break
            lr = lr_at(step / planned, params.lr)
            for g in opt.param_groups:
                g["lr"] = lr
            step += 1
            xs, ys, ws = [], [], []
            for _ in range(params.batch_size):
                s = tr[int(rng.integers(len(tr)))]
                img, xy, ign = augment(s, crop, rng, positive=rng.random() < 0.6)
                xs.append(img)
                ys.append(_gaussian_target(xy, crop // cell, crop // cell, cell, sigma))
                ws.append(_loss_weight(ign, crop // cell, crop // cell, cell))
            x = torch.from_numpy(np.stack(xs)).permute(0, 3, 1, 2).float().div_(255.0)
            x = x.contiguous(memory_format=torch.channels_last)
            y = torch.from_numpy(np.stack(ys))[:, None]
            wt = torch.from_numpy(np.stack(ws))[:, None] if has_ignore else None
            loss = focal_loss(net(x), y, wt)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        if not losses and best_state is not None:  # the time limit ended training
            break
        # Validate as inference runs: through ONNX Runtime when the network exports.
        det.backend = net_backend(net.eval(), params.threads, "auto")
        ap = validation_ap(det, va, params.m_per_px)
        res.val_ap.append(ap)
        if best_state is None or ap > res.val_ap[res.best_epoch]:
            res.best_epoch = epoch
            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
            since_best = 0
        else:
            since_best += 1
        if on_epoch is not None:
            on_epoch(epoch, float(np.mean(losses)) if losses else float("nan"), ap)
        if since_best >= params.patience or time.perf_counter() - t0 > params.time_limit_s:
            break
    res.seconds = time.perf_counter() - t0
    metrics = {
        "val_ap_per_epoch": [round(a, 4) for a in res.val_ap],
        "best_epoch": res.best_epoch,
        "best_val_ap": round(res.best_ap, 4),
        "train_frames": len(tr),
        "val_frames": len(va),
        "train_seconds": round(res.seconds, 1),
        "steps": step,
        "final_lr": lr,
        "seed": params.seed,
    }
    info = ModelInfo(**{**info.__dict__, "metrics": metrics})
    write_model_dir(out, info, best_state)
    return res


#: Where training takes the frames' poses from: the fast aligner's estimate (as inference
#: does) or the simulator's truth.
POSE_SOURCES = ("fast", "direct", "truth")


def flight_poses(flight_dir: str | Path, poses: str = "fast") -> dict[int, FloatArray]:
    """``H_img_to_world`` per frame of a flight: aligned (``"fast"``, ``"direct"``) or true."""
    from skyquery.detect.data import homographies
    from skyquery.flight.io import read_flight_dir

    if poses not in POSE_SOURCES:
        raise ParamError(f"expected poses among {', '.join(POSE_SOURCES)}, got {poses!r}")
    fd = read_flight_dir(flight_dir)
    if poses == "truth":
        return homographies(fd, None)
    from skyquery.align.run import align_flight, align_params

    return homographies(fd, align_flight(fd, poses, align_params(poses, 0.5)).table)


def flight_samples(
    flight_dir: str | Path,
    params: TrainParams,
    *,
    poses: str = "fast",
    annotations: Annotations | None = None,
    H_of: dict[int, FloatArray] | None = None,
) -> list[Sample]:
    """The training samples of one flight directory.

    ``annotations`` default to the simulator's ground truth (``groundtruth/objects.csv``);
    then every frame is annotated (a frame with no row has no object). With a user's
    annotations only the frames they name are. ``H_of`` (from :func:`flight_poses`) saves
    aligning the flight again when it is already aligned.
    """
    from skyquery.detect.data import flight_frames, from_groundtruth
    from skyquery.flight.io import read_flight_dir

    fd = read_flight_dir(flight_dir)
    if H_of is None:
        H_of = flight_poses(flight_dir, poses)
    if annotations is None:
        ann = from_groundtruth(fd.root, fd.flight.camera)
        annotated = set(H_of)
    else:
        ann = annotations
        annotated = {int(f) for f in np.unique(ann.frame_idx)}
    return collect(flight_frames(fd, H_of), ann, annotated, params, fd.flight.id)
