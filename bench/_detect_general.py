"""The general-purpose detector baseline of bench/detect.py: torchvision, trained from scratch.

Issue 17 asks for a standard detector trained on the same data with at least three times our
model's CPU-time budget. torchvision does not import beside the main environment's torch, so
this script runs in its own environment (``.venv-tv``: torch, torchvision, numpy; no skyquery)
and talks to the bench through ``.npz`` files (bench/_detect_general_data.py writes them)::

    .venv-tv/bin/python bench/_detect_general.py train --data TRAIN.npz --out DIR \
        --budget-s 360 --seed 0 --threads 1
    .venv-tv/bin/python bench/_detect_general.py detect --model DIR --data TEST.npz \
        --out DETS.npz --threads 2 [--min-score 0.05]
    .venv-tv/bin/python bench/_detect_general.py time --model DIR --data TEST.npz --n 16 \
        --threads 2

``train`` reads ``images`` uint8 (N, H, W, 3), ``boxes`` float32 (M, 4) ``x0, y0, x1, y1``
pixels and ``box_image`` int64 (M,); it holds out the last 20 % of the images (by index),
trains for ``--budget-s`` seconds of training (evaluation excluded, and reported apart;
wall time, or with ``--clock cpu`` the process's CPU time), evaluates the AP on
``--val-images`` of the held-out images (evenly spaced) every ``--eval-every-s``, keeps the
best weights in ``DIR/model.pt`` (state dict and the :class:`GeneralParams` that rebuild
it) and scores them on all held-out images at the end, with the history in
``DIR/metrics.json``. ``detect`` writes ``frame_idx`` (and ``flight`` when the
input has it), ``x0, y0, x1, y1`` (pixels of the input images), ``score`` and ``seconds``.
``time`` upscales the first ``--n`` images to 1920 x 1080 and times each frame end to end
(the tensor conversion and the resampling to the resolution the model was trained at
included), as bench/detect.py times our detector. Each command prints one JSON line last.

The detector (``--arch``) is FCOS (the default) or RetinaNet on a ResNet-18 FPN, or Faster
R-CNN on MobileNetV3, from torchvision, every layer trainable and nothing pretrained. It is
fitted to these small objects: the pyramid starts at the first stride at or under a quarter
of the median box side (stride 4 for 8 px pedestrians, 8 for 47 px cars) and has three
ResNet levels (later stages are not computed) plus a pooled one; FCOS's point sizes equal
the strides, so every box lands on the finest level, and RetinaNet's anchors there are the
box size; torchvision's transform does not rescale (the resampling is fixed, ``--upscale``).
Crops of 256 px are drawn around objects half of the time, flipped and turned by the eight
symmetries of a nadir view (``--jitter`` adds our trainer's scale, colour, blur and noise).
AdamW, a linear warm-up and a cosine over the time budget.

Scoring (:func:`centre_ap`, plain NumPy, importable without torch): within each image,
detections are taken highest score first and each hits the nearest unmatched truth whose
box centre is within ``hit_px``; over all images, COCO's 101-point interpolated AP.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import torch

#: COCO's recall levels.
RECALL_LEVELS = np.linspace(0.0, 1.0, 101)
#: The share of the images (the last, by index) held out for validation.
VAL_FRACTION = 0.2
#: Clocks the training budget can be counted on: wall time (the default, as our trainer
#: counts) or this process's CPU time (steady when other jobs share the machine).
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
#: Architectures: FCOS and RetinaNet on a ResNet-18 FPN, Faster R-CNN on MobileNetV3.
ARCHS = ("fcos", "retinanet", "frcnn_mobilenet")


# ------------------------------------------------------------------ scoring (NumPy only)


def average_precision(score: np.ndarray, tp: np.ndarray, n_truth: int) -> float:
    """COCO's 101-point interpolated AP of ranked detections (``tp``: a hit or not)."""
    if n_truth == 0:
        return float("nan")
    if len(score) == 0:
        return 0.0
    order = np.argsort(-np.asarray(score, dtype=np.float64), kind="mergesort")
    t = np.asarray(tp, dtype=bool)[order]
    tps, fps = np.cumsum(t), np.cumsum(~t)
    rec = tps / n_truth
    prec = np.maximum.accumulate((tps / (tps + fps))[::-1])[::-1]
    idx = np.searchsorted(rec, RECALL_LEVELS, side="left")
    return float(np.mean(np.where(idx < len(prec), prec[np.minimum(idx, len(prec) - 1)], 0.0)))


def match_centres(
    pred_image: np.ndarray, pred_xy: np.ndarray, pred_score: np.ndarray,
    true_image: np.ndarray, true_xy: np.ndarray, hit_px: float,
) -> np.ndarray:  # fmt: skip
    """Whether each detection hits a truth: greedy by score within each image, nearest first."""
    hit = np.zeros(len(pred_image), dtype=bool)
    for img in np.intersect1d(pred_image, true_image):
        pi = np.flatnonzero(pred_image == img)
        pi = pi[np.argsort(-pred_score[pi], kind="mergesort")]
        ti = np.flatnonzero(true_image == img)
        d = np.hypot(*(pred_xy[pi, None, :] - true_xy[None, ti, :]).transpose(2, 0, 1))
        d[d > hit_px] = np.inf
        # Greedy matching is sequential (each hit removes a truth), hence the loop; the
        # distances are computed at once.
        for r in range(len(pi)):
            k = int(np.argmin(d[r]))
            if np.isfinite(d[r, k]):
                hit[pi[r]] = True
                d[:, k] = np.inf
    return hit


def centre_ap(
    pred_image: np.ndarray, pred_xy: np.ndarray, pred_score: np.ndarray,
    true_image: np.ndarray, true_xy: np.ndarray, hit_px: float = 13.0,
) -> float:  # fmt: skip
    """AP where a detection hits a truth whose centre is within ``hit_px`` pixels."""
    if not hit_px > 0:
        raise ValueError(f"expected hit_px > 0, got {hit_px!r}")
    pi, ti = np.asarray(pred_image), np.asarray(true_image)
    pxy = np.asarray(pred_xy, dtype=np.float64).reshape(-1, 2)
    txy = np.asarray(true_xy, dtype=np.float64).reshape(-1, 2)
    ps = np.asarray(pred_score, dtype=np.float64)
    if not (len(pi) == len(pxy) == len(ps)) or len(ti) != len(txy):
        raise ValueError(
            f"expected columns of one length, got {len(pi)}, {len(pxy)}, {len(ps)} detections "
            f"and {len(ti)}, {len(txy)} truths"
        )
    return average_precision(ps, match_centres(pi, pxy, ps, ti, txy, hit_px), len(ti))


def box_centres(boxes: np.ndarray) -> np.ndarray:
    """(M, 2) centres of (M, 4) ``x0, y0, x1, y1`` boxes."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.column_stack([(b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2])


# ------------------------------------------------------------------ the model


@dataclass(frozen=True)
class GeneralParams:
    """What rebuilds a model, and how it was trained (``layers``: None picks by box size)."""

    arch: str = "fcos"
    box_px: float = 8.0
    layers: tuple[int, ...] | None = None
    fpn_channels: int = 64
    head_convs: int = 2
    upscale: float = 1.0
    image_mean: tuple[float, float, float] = (0.5, 0.5, 0.5)
    image_std: tuple[float, float, float] = (0.25, 0.25, 0.25)
    crop_px: int = 256
    batch: int = 4
    lr: float = 1e-3
    weight_decay: float = 1e-4
    warmup_fraction: float = 0.05
    object_crops: float = 0.5
    jitter: bool = False
    detections_per_img: int = 300

    def __post_init__(self) -> None:
        if self.arch not in ARCHS:
            raise ValueError(f"expected --arch of {', '.join(ARCHS)}, got {self.arch!r}")
        for name in ("box_px", "upscale", "lr"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"expected {name} > 0, got {getattr(self, name)!r}")
        if self.fpn_channels % 16:
            raise ValueError(f"expected fpn_channels a multiple of 16, got {self.fpn_channels}")
        if self.layers is not None:
            object.__setattr__(self, "layers", tuple(int(v) for v in self.layers))
            if not self.layers or min(self.layers) < 1 or max(self.layers) > 4:
                raise ValueError(f"expected ResNet layers among 1..4, got {self.layers}")

    def pyramid(self) -> tuple[int, ...]:
        """The ResNet stages read: from the one of stride <= box / 4 (min 4), three in all."""
        if self.layers is not None:
            return self.layers
        side = self.box_px * self.upscale
        first = int(np.clip(np.floor(np.log2(max(side / 4, 1.0))) - 1, 1, 2))
        return tuple(range(first, min(first + 3, 5)))


def _fixed_scale_transform(p: GeneralParams) -> Any:
    """torchvision's normalise-and-batch transform, with a fixed resampling factor.

    Its own resize sets the short side to ``min_size``, which would rescale crops and
    frames by different factors; here every input is resampled by ``scale`` (the model's
    ``upscale`` over the input's pixels per training pixel), and boxes go back the same way.
    """
    import torch
    from torchvision.models.detection.transform import GeneralizedRCNNTransform

    class FixedScaleTransform(GeneralizedRCNNTransform):
        scale: float = 1.0

        def resize(self, image: torch.Tensor, target: dict[str, Any] | None = None) -> Any:
            if self.scale == 1.0:
                return image, target
            image = torch.nn.functional.interpolate(
                image[None], scale_factor=self.scale, mode="bilinear", align_corners=False,
                recompute_scale_factor=False,
            )[0]  # fmt: skip
            if target is not None:
                target = {**target, "boxes": target["boxes"] * self.scale}
            return image, target

    t = FixedScaleTransform(1, 1, list(p.image_mean), list(p.image_std), size_divisible=32)
    t.scale = p.upscale
    return t


def _backbone(p: GeneralParams) -> Any:
    from torchvision.models import resnet18
    from torchvision.models.detection.backbone_utils import BackboneWithFPN

    # BatchNorm that trains (torchvision's detection default freezes it, which only suits
    # pretrained weights).
    body = resnet18(weights=None)
    layers = p.pyramid()
    return BackboneWithFPN(
        body, {f"layer{k}": str(i) for i, k in enumerate(layers)},
        [64 * 2 ** (k - 1) for k in layers], p.fpn_channels,
    )  # fmt: skip


def _strides(p: GeneralParams) -> list[int]:
    """Strides of the pyramid's levels (the FPN adds a max-pooled level on top)."""
    s = [2 ** (k + 1) for k in p.pyramid()]
    return [*s, s[-1] * 2]


def _fcos(p: GeneralParams) -> Any:
    from torchvision.models.detection import FCOS
    from torchvision.models.detection.anchor_utils import AnchorGenerator
    from torchvision.models.detection.fcos import FCOSHead

    st = _strides(p)
    return FCOS(
        _backbone(p), num_classes=2,
        anchor_generator=AnchorGenerator(tuple((s,) for s in st), ((1.0,),) * len(st)),
        head=FCOSHead(p.fpn_channels, 1, 2, num_convs=p.head_convs),
        score_thresh=0.05, detections_per_img=p.detections_per_img, topk_candidates=1000,
    )  # fmt: skip


def _retinanet(p: GeneralParams) -> Any:
    from functools import partial

    import torch
    from torchvision.models.detection import RetinaNet
    from torchvision.models.detection.anchor_utils import AnchorGenerator
    from torchvision.models.detection.retinanet import RetinaNetHead

    # Anchors of the box size at the finest level, then doubling: one scale and one ratio
    # per level (the boxes are squares of one size per class).
    st = _strides(p)
    side = p.box_px * p.upscale
    sizes = tuple((side * s / st[0],) for s in st)
    head = RetinaNetHead(p.fpn_channels, 1, 2, norm_layer=partial(torch.nn.GroupNorm, 16))
    return RetinaNet(
        _backbone(p), num_classes=2,
        anchor_generator=AnchorGenerator(sizes, ((1.0,),) * len(st)), head=head,
        score_thresh=0.05, detections_per_img=p.detections_per_img, topk_candidates=1000,
    )  # fmt: skip


def _frcnn_mobilenet(p: GeneralParams) -> Any:
    from functools import partial

    import torch
    from torchvision.models import mobilenet_v3_large
    from torchvision.models.detection import FasterRCNN
    from torchvision.models.detection.anchor_utils import AnchorGenerator
    from torchvision.models.detection.backbone_utils import _mobilenet_extractor

    # torchvision's own builder fixes anchors of 32 to 512 px; these boxes are 8 to 47 px.
    # MobileNetV3's BatchNorm momentum (0.01) is for long runs: in a few hundred steps its
    # running statistics would stay near their initial values, and eval mode would use them.
    bn = partial(torch.nn.BatchNorm2d, eps=0.001, momentum=0.1)
    body = _mobilenet_extractor(mobilenet_v3_large(weights=None, norm_layer=bn), True, 6)
    side = p.box_px * p.upscale
    sizes = ((side / 2, side, side * 2),) * 3
    return FasterRCNN(
        body, num_classes=2, rpn_anchor_generator=AnchorGenerator(sizes, ((0.5, 1.0, 2.0),) * 3),
        box_score_thresh=0.05, box_detections_per_img=p.detections_per_img,
        # Fewer proposals and sampled regions than the defaults (2000 and 512 per image):
        # their box head is most of a step's time on a CPU.
        rpn_pre_nms_top_n_train=1000, rpn_post_nms_top_n_train=500,
        rpn_pre_nms_top_n_test=1000, rpn_post_nms_top_n_test=500, box_batch_size_per_image=128,
    )  # fmt: skip


BUILDERS = {"fcos": _fcos, "retinanet": _retinanet, "frcnn_mobilenet": _frcnn_mobilenet}


def build(p: GeneralParams) -> Any:
    """The untrained detector of ``p``, with the fixed-scale transform."""
    model = BUILDERS[p.arch](p)
    model.transform = _fixed_scale_transform(p)
    return model


def save(model: Any, p: GeneralParams, out: Path) -> None:
    import torch

    torch.save({"params": asdict(p), "state_dict": model.state_dict()}, out / "model.pt")


def load(model_dir: Path) -> tuple[Any, GeneralParams]:
    """The trained model of ``model_dir`` in eval mode, and its params."""
    import torch

    path = model_dir / "model.pt"
    if not path.is_file():
        raise FileNotFoundError(f"expected a model at {path}, got a missing path")
    blob = torch.load(path, map_location="cpu", weights_only=True)
    # Fields this version knows (a model saved by an older one may carry others).
    known = {f.name for f in fields(GeneralParams)}
    d = {k: v for k, v in blob["params"].items() if k in known}
    for k in ("layers", "image_mean", "image_std"):
        if d.get(k) is not None:
            d[k] = tuple(d[k])
    p = GeneralParams(**d)
    model = build(p)
    model.load_state_dict(blob["state_dict"])
    # oneDNN's convolutions run faster on channels-last weights at inference (training steps
    # do not); the detections are the same.
    return model.to(memory_format=torch.channels_last).eval(), p


# ------------------------------------------------------------------ data


def _read(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise FileNotFoundError(f"expected an .npz file at {path}, got a missing path")
    with np.load(path) as z:
        missing = [k for k in keys if k not in z.files]
        if missing:
            raise KeyError(f"expected {', '.join(keys)} in {path}, got no {', '.join(missing)}")
        return {k: z[k] for k in z.files}


def _to_tensor(img: np.ndarray) -> torch.Tensor:
    import torch

    return torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1).float().div_(255.0)


class CropSampler:
    """Random training crops with their boxes, half of them around an object.

    Always flipped and turned; with ``jitter`` also, as our trainer does, a scale of 0.8 to
    1.25, a gain (0.75 to 1.25) and an offset (up to 25 levels) per colour channel, a blur
    40 % of the time and sensor noise.
    """

    def __init__(
        self, images: np.ndarray, boxes: np.ndarray, box_image: np.ndarray,
        p: GeneralParams, rng: np.random.Generator,
    ) -> None:  # fmt: skip
        self.images, self.boxes, self.box_image, self.p, self.rng = images, boxes, box_image, p, rng
        self.centres = box_centres(boxes)

    def crop(self, c: int) -> tuple[np.ndarray, np.ndarray]:
        """A ``c`` px square crop (at most the image's side) and its boxes, turned at random."""
        n, h, w = self.images.shape[:3]
        c = min(c, h, w)
        if len(self.boxes) and self.rng.random() < self.p.object_crops:
            k = int(self.rng.integers(len(self.boxes)))
            i = int(self.box_image[k])
            # The object anywhere in the crop, not at its centre.
            cx, cy = self.centres[k] - self.rng.uniform(0.1 * c, 0.9 * c, 2)
            x0, y0 = int(np.clip(cx, 0, w - c)), int(np.clip(cy, 0, h - c))
        else:
            i = int(self.rng.integers(n))
            x0, y0 = int(self.rng.integers(w - c + 1)), int(self.rng.integers(h - c + 1))
        img = self.images[i, y0 : y0 + c, x0 : x0 + c]
        m = self.box_image == i
        b = self.boxes[m] - [x0, y0, x0, y0]
        ctr = self.centres[m] - [x0, y0]
        b = np.clip(b[((ctr >= 0) & (ctr < c)).all(axis=1)], 0, c)
        b = b[(b[:, 2] - b[:, 0] >= 1) & (b[:, 3] - b[:, 1] >= 1)]
        # The eight symmetries of the square: a nadir view has no up.
        if self.rng.random() < 0.5:
            img, b = img[:, ::-1], np.column_stack([c - b[:, 2], b[:, 1], c - b[:, 0], b[:, 3]])
        if self.rng.random() < 0.5:
            img, b = img[::-1], np.column_stack([b[:, 0], c - b[:, 3], b[:, 2], c - b[:, 1]])
        if self.rng.random() < 0.5:
            img, b = img.transpose(1, 0, 2), b[:, [1, 0, 3, 2]]
        return img, b.reshape(-1, 4).astype(np.float32)

    def sample(self) -> tuple[torch.Tensor, np.ndarray]:
        """One training crop as a (3, crop, crop) tensor in [0, 1], and its boxes."""
        import torch
        from torchvision.transforms.functional import gaussian_blur

        c, rng = self.p.crop_px, self.rng
        if not self.p.jitter:
            img, b = self.crop(c)
            return _to_tensor(img), b
        scale = float(np.exp(rng.uniform(np.log(0.8), np.log(1.25))))
        img, b = self.crop(round(c / scale))
        t = _to_tensor(img)
        out = min(c, round(t.shape[-1] * scale))
        if out != t.shape[-1]:
            b = b * np.float32(out / t.shape[-1])
            t = torch.nn.functional.interpolate(
                t[None], size=(out, out), mode="bilinear", align_corners=False, antialias=True
            )[0]
        gain = torch.from_numpy(rng.uniform(0.75, 1.25, 3).astype(np.float32))
        bias = torch.from_numpy(rng.uniform(-25, 25, 3).astype(np.float32) / 255)
        t = t * gain[:, None, None] + bias[:, None, None]
        if rng.random() < 0.4:
            t = gaussian_blur(t, [5, 5], [float(rng.uniform(0.3, 1.2))] * 2)
        noise = rng.standard_normal(t.shape, dtype=np.float32) * np.float32(rng.uniform(0, 6) / 255)
        return (t + torch.from_numpy(noise)).clamp_(0.0, 1.0), b

    def batch(self) -> tuple[list[torch.Tensor], list[dict[str, torch.Tensor]]]:
        import torch

        imgs, targets = [], []
        for _ in range(self.p.batch):
            t, b = self.sample()
            imgs.append(t)
            targets.append(
                {"boxes": torch.from_numpy(b), "labels": torch.ones(len(b), dtype=torch.int64)}
            )
        return imgs, targets


def predict(
    model: Any, images: np.ndarray, batch: int = 2, px_scale: float = 1.0
) -> list[dict[str, np.ndarray]]:
    """Boxes (input pixels) and scores of each image; ``px_scale``: input px per training px."""
    import torch

    model.eval()
    model.transform.scale = float(model.transform.scale) / px_scale
    try:
        out = []
        with torch.inference_mode():
            for s in range(0, len(images), batch):
                for r in model([_to_tensor(im) for im in images[s : s + batch]]):
                    out.append({"boxes": r["boxes"].numpy(), "scores": r["scores"].numpy()})
    finally:
        model.transform.scale = float(model.transform.scale) * px_scale
    return out


def evaluate(
    model: Any, images: np.ndarray, boxes: np.ndarray, box_image: np.ndarray, hit_px: float
) -> float:
    """Centre AP of ``model`` on ``images`` (``box_image`` indexes them)."""
    res = predict(model, images)
    pi = np.concatenate([np.full(len(r["scores"]), k) for k, r in enumerate(res)])
    pb = np.concatenate([r["boxes"] for r in res]).reshape(-1, 4)
    ps = np.concatenate([r["scores"] for r in res])
    return centre_ap(pi, box_centres(pb), ps, box_image, box_centres(boxes), hit_px)


# ------------------------------------------------------------------ commands


def _setup(threads: int, seed: int = 0) -> None:
    import torch

    torch.set_num_threads(threads)
    torch.manual_seed(seed)


def cmd_train(a: argparse.Namespace) -> dict[str, Any]:
    import torch

    _setup(a.threads, a.seed)
    d = _read(a.data, ("images", "boxes", "box_image"))
    images, boxes, box_image = d["images"], d["boxes"].astype(np.float32), d["box_image"]
    n = len(images)
    n_val = max(1, round(VAL_FRACTION * n))
    n_tr = n - n_val
    if n_tr < 1:
        raise ValueError(f"expected at least 2 images in {a.data}, got {n}")
    tr, va = box_image < n_tr, box_image >= n_tr
    val_pick = np.arange(n_tr, n)
    if a.val_images and a.val_images < n_val:
        val_pick = np.unique(np.linspace(n_tr, n - 1, a.val_images).round().astype(np.int64))
    vm = np.isin(box_image, val_pick)
    val_box_image = np.searchsorted(val_pick, box_image[vm])
    sample = images[: min(n_tr, 64)].reshape(-1, 3)[::97]
    side = boxes[tr][:, 2:] - boxes[tr][:, :2]
    p = GeneralParams(
        arch=a.arch, box_px=float(np.median(side)) if len(side) else 8.0,
        layers=tuple(int(v) for v in a.layers.split(",")) if a.layers else None,
        fpn_channels=a.fpn_channels, head_convs=a.head_convs, upscale=a.upscale,
        image_mean=tuple(float(v) for v in sample.mean(axis=0) / 255),  # type: ignore[arg-type]
        image_std=tuple(float(v) for v in sample.std(axis=0) / 255),  # type: ignore[arg-type]
        crop_px=a.crop_px, batch=a.batch, lr=a.lr, jitter=a.jitter,
    )  # fmt: skip
    model = build(p)
    n_params = sum(int(t.numel()) for t in model.parameters())
    sampler = CropSampler(images[:n_tr], boxes[tr], box_image[tr], p, np.random.default_rng(a.seed))
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=p.weight_decay)
    a.out.mkdir(parents=True, exist_ok=True)
    history: list[dict[str, float]] = []
    best_ap, best_state = -1.0, copy.deepcopy(model.state_dict())
    train_s = eval_s = 0.0
    steps, losses = 0, list[float]()
    next_eval = a.eval_every_s

    def run_eval() -> None:
        nonlocal best_ap, best_state, eval_s
        t0 = time.perf_counter()
        ap = evaluate(model, images[val_pick], boxes[vm], val_box_image, a.hit_px)
        ap = 0.0 if math.isnan(ap) else ap
        dt = time.perf_counter() - t0
        eval_s += dt
        loss = float(np.mean(losses[-50:])) if losses else float("nan")
        history.append({"train_s": round(train_s, 1), "step": steps, "val_ap": round(ap, 4),
                        "loss": round(loss, 4), "eval_s": round(dt, 1)})  # fmt: skip
        print(json.dumps(history[-1]), file=sys.stderr, flush=True)
        if ap > best_ap:
            best_ap, best_state = ap, copy.deepcopy(model.state_dict())
        model.train()

    clock = CLOCKS[a.clock]
    model.train()
    while train_s < a.budget_s:
        t0 = clock()
        frac = train_s / a.budget_s
        warm = min(1.0, frac / p.warmup_fraction) if p.warmup_fraction > 0 else 1.0
        for g in opt.param_groups:
            g["lr"] = p.lr * warm * 0.5 * (1 + math.cos(math.pi * frac))
        imgs, targets = sampler.batch()
        loss = sum(model(imgs, targets).values())
        opt.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[union-attr]
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        opt.step()
        losses.append(float(loss.detach()))  # type: ignore[union-attr]
        steps += 1
        train_s += clock() - t0
        if train_s >= next_eval and train_s < a.budget_s:
            run_eval()
            next_eval += a.eval_every_s
    run_eval()
    model.load_state_dict(best_state)
    save(model, p, a.out)
    t0 = time.perf_counter()
    full_ap = evaluate(model, images[n_tr:], boxes[va], box_image[va] - n_tr, a.hit_px)
    eval_s += time.perf_counter() - t0
    fpn = p.arch != "frcnn_mobilenet"
    metrics = {
        "model": f"{p.arch}_resnet18_fpn" if fpn else p.arch, "params": n_params,
        "config": asdict(p), "pyramid_layers": list(p.pyramid()) if fpn else None,
        "val_ap": history, "best_val_ap": round(best_ap, 4),
        "best_val_ap_all_held_out": round(full_ap, 4), "val_images": len(val_pick),
        "held_out_images": n_val, "steps": steps, "train_seconds": round(train_s, 1),
        "eval_seconds": round(eval_s, 1), "budget_s": a.budget_s, "clock": a.clock,
        "threads": a.threads, "seed": a.seed, "hit_px": a.hit_px,
    }  # fmt: skip
    (a.out / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n", encoding="utf-8")
    return {k: v for k, v in metrics.items() if k not in ("config", "val_ap")}


def cmd_detect(a: argparse.Namespace) -> dict[str, Any]:
    _setup(a.threads)
    d = _read(a.data, ("images", "frame_idx"))
    model, _ = load(a.model)
    model.score_thresh = a.min_score
    if hasattr(model, "roi_heads"):
        model.roi_heads.score_thresh = a.min_score
    t0 = time.perf_counter()
    res = predict(model, d["images"])
    seconds = time.perf_counter() - t0
    counts = [len(r["scores"]) for r in res]
    b = np.concatenate([r["boxes"] for r in res]).reshape(-1, 4).astype(np.float64)
    cols: dict[str, Any] = {
        "frame_idx": np.repeat(d["frame_idx"].astype(np.int64), counts),
        "x0": b[:, 0], "y0": b[:, 1], "x1": b[:, 2], "y1": b[:, 3],
        "score": np.concatenate([r["scores"] for r in res]).astype(np.float64),
    }  # fmt: skip
    if "flight" in d:
        cols["flight"] = np.repeat(d["flight"].astype(np.int64), counts)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(a.out, **cols, seconds=np.float64(seconds))
    return {"images": len(res), "detections": int(sum(counts)), "seconds": round(seconds, 2),
            "out": str(a.out)}  # fmt: skip


def cmd_time(a: argparse.Namespace) -> dict[str, Any]:
    import torch

    _setup(a.threads)
    d = _read(a.data, ("images",))
    model, p = load(a.model)
    imgs = d["images"][: a.n]
    h0 = imgs.shape[1]
    hd = torch.nn.functional.interpolate(
        torch.from_numpy(imgs).permute(0, 3, 1, 2).float(), size=(1080, 1920), mode="bilinear",
        align_corners=False,
    )  # fmt: skip
    frames = [f.round().clamp(0, 255).byte().permute(1, 2, 0).numpy() for f in hd]
    px_scale = 1080 / h0
    predict(model, np.stack(frames[:1]), batch=1, px_scale=px_scale)  # warm-up
    t0 = time.perf_counter()
    for f in frames:
        predict(model, f[None], batch=1, px_scale=px_scale)
    dt = (time.perf_counter() - t0) / len(frames)
    work = [round(1920 * p.upscale / px_scale), round(1080 * p.upscale / px_scale)]
    return {"fps_1080p": round(1 / dt, 3), "ms_per_frame_1080p": round(1000 * dt, 1),
            "frames": len(frames), "threads": a.threads, "processed_px": work}  # fmt: skip


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train from scratch within a time budget")
    t.add_argument("--data", type=Path, required=True)
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--budget-s", type=float, required=True, help="seconds of training")
    t.add_argument("--clock", choices=sorted(CLOCKS), default="wall", help="of the budget")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--threads", type=int, default=1)
    t.add_argument("--hit-px", type=float, default=13.0, help="hit distance of centres")
    t.add_argument("--eval-every-s", type=float, default=60.0, help="of training time")
    t.add_argument("--val-images", type=int, default=20, help="evaluated each time (0: all)")
    t.add_argument("--arch", choices=ARCHS, default="fcos")
    t.add_argument("--layers", default="", help="ResNet stages, e.g. 1,2,3 (default: by size)")
    t.add_argument("--fpn-channels", type=int, default=64)
    t.add_argument("--head-convs", type=int, default=2, help="FCOS head depth")
    t.add_argument("--upscale", type=float, default=1.0, help="input resampling factor")
    t.add_argument("--crop-px", type=int, default=256)
    t.add_argument("--batch", type=int, default=4)
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--jitter", action="store_true", help="scale, colour, blur, noise too")
    d = sub.add_parser("detect", help="detect on the images of an .npz")
    d.add_argument("--model", type=Path, required=True)
    d.add_argument("--data", type=Path, required=True)
    d.add_argument("--out", type=Path, required=True)
    d.add_argument("--threads", type=int, default=2)
    d.add_argument("--min-score", type=float, default=0.05)
    m = sub.add_parser("time", help="time per frame at 1920 x 1080")
    m.add_argument("--model", type=Path, required=True)
    m.add_argument("--data", type=Path, required=True)
    m.add_argument("--n", type=int, default=16)
    m.add_argument("--threads", type=int, default=2)
    return ap


COMMANDS = {"train": cmd_train, "detect": cmd_detect, "time": cmd_time}


def main(argv: list[str] | None = None) -> None:
    # A CUDA build of torch, run on the CPU: hide the GPUs before torch is imported.
    os.environ["CUDA_VISIBLE_DEVICES"] = ""
    a = parser().parse_args(argv)
    try:
        out = COMMANDS[a.cmd](a)
    except (FileNotFoundError, KeyError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
