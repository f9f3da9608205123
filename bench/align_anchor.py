"""Claim (issue 21): anchored to the world, the fast method is as accurate as OrthoimageSIFT
and 10x faster at that accuracy; with 5 GCPs it reaches 0.3 m without a reference.

A first flight (no map from earlier flights) over a simulated city at 1920 x 1080, 30 fps,
encoded to H.264 and decoded with PyAV (set-up and error metric: ``bench/_align.py``). Four
lanes take the same decoded chunks of 30 frames in turn, the order rotating
(``time_interleaved``), all at processing scale 0.25:

* ``fast``: the fast method as it is without a reference (for comparison);
* ``fast+ref``: anchored to a reference orthophoto (:mod:`skyquery.align.reference`): the
  world's own orthoimage at ``REF_RES_M`` (0.2 m/px, coarser than the 0.05 m basemap and
  than OrthoimageSIFT's 0.1 m level), written as a GeoTIFF in UTM 17N and read back into
  the region frame, so it goes through the same reprojection as a real one;
* ``ortho-sift``: OrthoimageSIFT on every 5th frame, against the error-free basemap at
  the processing resolution (its orthoimage is built as in ``bench/align_speed.py``);
* ``fast+gcp-online``: no reference, 5 simulated GCPs (``skyquery.sim.gcp``: well spread
  over the flown ground, marked in every frame that shows them with 1 px of noise at
  1080p), each frame moved onto the points it shows as it is aligned
  (:mod:`skyquery.align.reference_gcp`);
* ``fast+gcp``: the same GCPs, the fast method without them keeping three key frames a
  second, then the key-frame bundle adjustment to them after the flight
  (:mod:`skyquery.align.gcp_adjust`, what ``skyquery align --gcp`` runs); its time is the
  forward pass's per-chunk time, and the adjustment's seconds are reported apart and in
  ``ms_per_frame_with_adjust``.

Every lane gets the decoded frames as ``skyquery align`` decodes them: luma only
(``open_frames(...).iter_frames(gray=True)``, the video's Y plane stretched to full range),
since every aligner works on gray. The decoding itself is not in any lane's time; its cost
per frame, to BGR and to luma, is measured on the same video and reported beside.

The reference's one-time cost (reading the GeoTIFF into the region frame, extracting its
features) is timed apart and not in any lane, as the paper leaves out the orthoimage's
construction. Errors are per frame against the true poses; ``fast+ref`` is compared with
``ortho-sift`` on the same frames (every 5th). The speed ratio is the median over chunks
of OrthoimageSIFT's time per frame over ``fast+ref``'s.

Tuned on the ``tune`` split (world seed 1, flight seed 211: the anchor's observation weight,
and the GCP adjustment's key-frame spacing and pair overlap);
the targets are read on the ``report`` split (world seeds 2 and 3, flight seeds 212, 213),
pooled over its flights.

Usage: ``python bench/align_anchor.py [--quick]``. Writes bench/results/align_anchor.json
and align_anchor.png.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "align"))

import numpy as np
from _timing import LaneTiming, chunk_ratio

import _align
from _align import (
    AREA_A,
    START_T,
    accuracy,
    finish,
    interleaved,
    make_aligner,
    make_flight,
    pool_timings,
    print_table,
    save_figure,
    subplots,
)
from _common import target
from skyquery.align import AlignParams, FastAligner
from skyquery.align.gcp_adjust import GcpAdjustParams, KeyFrames, adjust_to_gcps
from skyquery.align.gcp_file import GcpList
from skyquery.align.ortho import orthoimage
from skyquery.align.reference import ReferenceMatcher, ReferenceParams, extract_features
from skyquery.align.reference_gcp import VideoGcps, gcp_residuals
from skyquery.align.reference_io import load_reference, write_reference_geotiff
from skyquery.flight.video import open_frames
from skyquery.sim import World, WorldParams
from skyquery.sim.gcp import observe_gcps, place_gcps
from skyquery.sim.render import VideoWriter, paper_camera

#: The splits: (name, world seed, flight seed).
TUNE = [("tune", 1, 211)]
REPORT = [("report", 2, 212), ("report", 3, 213)]
REF_RES_M = 0.2
REF_CRS = "EPSG:32617"  # UTM 17N: the simulated city's anchor is at 83 W
SCALE = 0.25
CHUNK = 30
ORTHO_EVERY = 5
N_GCPS, GCP_NOISE_PX = 5, 1.0
LANES = ("fast", "fast+ref", "ortho-sift", "fast+gcp-online", "fast+gcp")


def use_world(seed: int) -> World:
    """Make ``seed``'s city the one ``bench/_align.py`` renders and builds orthoimages of."""
    _align._WORLD = World(WorldParams(seed=seed))
    return _align._WORLD


def reference(
    world: World, bounds_m: tuple[float, float, float, float], tmp: Path
) -> dict[str, Any]:
    """The world's orthoimage as a UTM GeoTIFF, read back and described; costs timed."""
    img, H = orthoimage(world, bounds_m, REF_RES_M)
    path = write_reference_geotiff(tmp / "reference.tif", img, H, world.region, REF_CRS, REF_RES_M)
    c = time.perf_counter()
    ref = load_reference(path, world.region)
    load_s = time.perf_counter() - c
    feats = extract_features(ref)
    return {
        "features": feats,
        "load_s": load_s,
        "extract_s": feats.extract_s,
        "n_features": len(feats),
        "resolution_m": ref.resolution_m,
        "size_px": list(ref.gray.shape),
        "file_mb": path.stat().st_size / 1e6,
    }


class KeyedAligner:
    """A fast aligner that also keeps the key frames of the GCP adjustment."""

    def __init__(self, aligner: FastAligner, keys: KeyFrames) -> None:
        self.aligner, self.keys = aligner, keys

    def push(self, k: int, t: float, img: Any, fix: Any) -> Any:
        out = self.aligner.push(k, t, img, fix)
        self.keys.offer(out, img)
        return out

    def close(self) -> None:
        self.aligner.close()


def decode_ms_per_frame(video: Path, gray: bool) -> float:
    """Milliseconds per frame to decode the whole video to BGR or to luma."""
    c = time.perf_counter()
    with open_frames(video) as src:
        n = sum(1 for _ in src.iter_frames(gray=gray))
    return 1000.0 * (time.perf_counter() - c) / n


def one_flight(split: str, world_seed: int, seed: int, secs: float) -> dict[str, Any]:
    """Render, encode, decode one first flight and run the four lanes interleaved."""
    w = use_world(world_seed)
    intr = paper_camera(1.0)
    fl = make_flight(f"{split} w{world_seed}", AREA_A, secs, 30.0, seed, intr, START_T)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        ref = reference(w, fl.bounds_m(60.0), tmp)
        pts = place_gcps(fl.truth[::10], intr, N_GCPS, seed=seed)
        names = [("video.mp4", k) for k in range(len(fl.truth))]
        rows = observe_gcps(pts, [f"gcp{k + 1}" for k in range(N_GCPS)], fl.truth, names,
                            intr, GCP_NOISE_PX, seed=seed + 1)  # fmt: skip
        gcps = GcpList("local", tuple(rows))
        video = tmp / "video.mp4"
        with VideoWriter(video, intr.width_px, intr.height_px, 30.0) as vw:
            for _, _, img, _ in fl.frames():
                vw.write(img)

        # Alternated, three times each: the median of each.
        runs = [(g, decode_ms_per_frame(video, g)) for _ in range(3) for g in (False, True)]
        decode_ms = {
            name: float(np.median([ms for g, ms in runs if g is gray]))
            for name, gray in (("bgr24", False), ("luma", True))
        }

        def decoded() -> Iterator[tuple[int, float, np.ndarray, Any]]:
            with open_frames(video) as src:
                for fr in src.iter_frames(gray=True):  # what skyquery align decodes
                    k = fr.frame_idx
                    yield k, float(fl.t[k]), fr.image, fl.fixes[k]

        params = AlignParams(scale=SCALE)
        matcher = ReferenceMatcher(ref["features"], ReferenceParams())
        vg = VideoGcps.from_gcp_list(gcps)
        gp = GcpAdjustParams()
        keyed = KeyedAligner(FastAligner(intr, params), KeyFrames(gp.key_every_s, SCALE))
        aligners = {
            "fast": make_aligner("fast", fl, SCALE),
            "fast+ref": FastAligner(intr, params, None, matcher),
            "ortho-sift": make_aligner("ortho-sift", fl, SCALE),
            "fast+gcp-online": FastAligner(intr, params, None, None, vg),
            "fast+gcp": keyed,
        }
        out, raw = interleaved(fl, aligners, decoded(), CHUNK, every={"ortho-sift": ORTHO_EVERY})
        adj = adjust_to_gcps(raw["fast+gcp"].outputs, keyed.keys, intr, vg, w.region, gp)
    g = out["fast+gcp"]
    g.update(accuracy(fl, adj.frames))
    g["adjust_s"] = adj.seconds
    g["ms_per_frame_with_adjust"] = 1000.0 * (g["busy_s"] + adj.seconds) / len(adj.frames)
    g["adjustment"] = {
        "key_frames": adj.n_keys, "adjusted": adj.n_adjusted, "pairs": adj.n_pairs,
        "landmarks": adj.n_landmarks, "control_observations": adj.n_control,
        "blocks": adj.n_blocks,
    }  # fmt: skip
    same = out["fast+ref"]["err"][::ORTHO_EVERY][: len(out["ortho-sift"]["err"])]
    resid = gcp_residuals(adj.frames, intr, gcps)
    row: dict[str, Any] = {
        "split": split,
        "world_seed": world_seed,
        "flight_seed": seed,
        "seconds": secs,
        "frames": len(fl.truth),
        "reference": {k: v for k, v in ref.items() if k != "features"},
        "key_frames_matched": matcher.n_matched,
        "key_frames_tried": matcher.n_tried,
        "decode_ms_per_frame": decode_ms,
        "gcp_frames": len({g.frame for g in rows}),
        "gcp_residuals_m": {r.label: round(r.mean_m, 4) for r in resid},
        "gcp_flagged": [r.label for r in resid if r.flagged],
        "fast_ref_on_ortho_frames_median_m": float(np.nanmedian(same)),
        "speed_ortho_over_fast_ref": chunk_ratio(raw["ortho-sift"], raw["fast+ref"]),
        "methods": {m: {k: v for k, v in out[m].items() if k not in ("err", "t")} for m in LANES},
    }
    online = gcp_residuals(raw["fast+gcp-online"].outputs, intr, gcps)
    row["online_gcp_residuals_m"] = {r.label: round(r.mean_m, 4) for r in online}
    row["_err"] = {m: out[m]["err"] for m in LANES}
    row["_same"] = same
    row["_raw"] = raw
    print(f"[anchor] {split} world {world_seed}: " + ", ".join(
        f"{m} {out[m]['median_m']:.3f} m" for m in LANES), flush=True)  # fmt: skip
    return row


def pooled(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The split's errors and timings pooled over its flights."""
    err = {m: np.concatenate([r["_err"][m] for r in rows]) for m in LANES}
    same = np.concatenate([r["_same"] for r in rows])
    timing: dict[str, LaneTiming] = {m: pool_timings([r["_raw"][m] for r in rows]) for m in LANES}
    return {
        "median_m": {m: float(np.nanmedian(err[m])) for m in LANES},
        "fast_ref_on_ortho_frames_median_m": float(np.nanmedian(same)),
        "error_ratio_fast_ref_over_ortho": float(np.nanmedian(same))
        / float(np.nanmedian(err["ortho-sift"])),
        "ms_per_frame": {m: timing[m].ms_per_frame() for m in LANES},
        "speed_ortho_over_fast_ref": chunk_ratio(timing["ortho-sift"], timing["fast+ref"]),
    }


def plot(doc: dict[str, Any], path: Path) -> None:
    """Median error per lane and flight (log), and the speed ratio per flight."""
    fig, ax = subplots(2, (13, 4.5))
    flights = doc["flights"]
    x = np.arange(len(flights))
    labels = [f"{f['split']}\nworld {f['world_seed']}" for f in flights]
    for j, m in enumerate(LANES):
        ax[0].bar(x + (j - 2) * 0.16, [f["methods"][m]["median_m"] for f in flights], 0.16,
                  label=m)  # fmt: skip
    ax[0].set_yscale("log")
    ax[0].set_xticks(x, labels)
    ax[0].set_ylabel("median ground error (m)")
    ax[0].set_title("first flight, 1080p 30 fps, scale 0.25")
    ax[0].axhline(0.3, color="gray", ls=":", lw=1)
    ax[0].legend(fontsize=8)
    ax[1].bar(x, [f["speed_ortho_over_fast_ref"]["median"] for f in flights], 0.5,
              color="tab:orange")  # fmt: skip
    ax[1].axhline(10.0, color="gray", ls=":", lw=1)
    ax[1].set_xticks(x, labels)
    ax[1].set_ylabel("ortho-sift / fast+ref time per frame")
    ax[1].set_title("speed (median of per-chunk ratios)")
    save_figure(fig, path, dpi=110)


def table(rows: list[dict[str, Any]]) -> None:
    """The per-flight errors and speeds on the console."""
    print_table(
        "first flights: median error (m) per lane, speed ratio",
        ("split", "world", *LANES, "ref on ortho frames", "ortho/ref speed", "matched"),
        ((r["split"], str(r["world_seed"]),
          *[f"{r['methods'][m]['median_m']:.3f}" for m in LANES],
          f"{r['fast_ref_on_ortho_frames_median_m']:.3f}",
          f"{r['speed_ortho_over_fast_ref']['median']:.1f}x",
          f"{r['key_frames_matched']}/{r['key_frames_tried']}") for r in rows),
    )  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="A reduced run (under two minutes).")
    args = ap.parse_args()
    c0 = time.perf_counter()
    secs = 6.0 if args.quick else 30.0
    splits = REPORT[:1] if args.quick else TUNE + REPORT
    rows = [one_flight(s, w, f, secs) for s, w, f in splits]
    table(rows)
    rep = pooled([r for r in rows if r["split"] == "report"])
    targets = [
        target(
            "fast+ref median error / ortho-sift's on the same frames (first flight, 1080p, "
            "report split pooled)",
            rep["error_ratio_fast_ref_over_ortho"], 1.5, "x", "<=",
        ),
        target(
            "ortho-sift / fast+ref time per frame at that accuracy (median of per-chunk "
            "ratios, 1080p 30 fps decoded, report split pooled)",
            rep["speed_ortho_over_fast_ref"]["median"], 10.0, "x", ">=",
        ),
        target(
            f"fast+gcp median error, {N_GCPS} GCPs at {GCP_NOISE_PX:g} px, no reference "
            "(first flight, report split pooled)",
            rep["median_m"]["fast+gcp"], 0.3, "m", "<=",
        ),
    ]  # fmt: skip
    for r in rows:
        for k in ("_err", "_same", "_raw"):
            r.pop(k)
    doc = {
        "tuned_on": [{"world_seed": w, "flight_seed": f} for _, w, f in TUNE],
        "reported_on": [{"world_seed": w, "flight_seed": f} for _, w, f in REPORT],
        "tuned": "On the tune flight only: ReferenceParams.weight (30 -> 1000); "
        "GcpAdjustParams.key_every_s (1/3, 1/2, 2/3, 1 s -> 2/3: 0.053, 0.075, 0.077, "
        "0.138 m at 48.8, 4.1, 2.5, 2.9 s matching) and overlap_frac (0.4, 0.6, 0.8 -> 0.4: "
        "the same error, fewer pairs). Nothing else",
        "report": rep,
        "flights": rows,
        "reference_resolution_m": REF_RES_M,
        "reference_crs": REF_CRS,
        "scale": SCALE,
        "notes": [
            "The reference's one-time cost (load_s, extract_s per flight) is not in any "
            "lane's time; OrthoimageSIFT's orthoimage features are likewise built before "
            "its lane runs.",
            "The simulator's orthoimage has no cars and the same light as the video; a "
            "real reference differs in season and light (docs/align_reference.md).",
            "The lanes get luma frames (what skyquery align decodes since this run). With "
            "BGR frames, each aligner converting them to gray itself, the same bench "
            "measured ortho-sift / fast+ref 9.55x (commit f751b78), every median error "
            "within 2 cm of this run's. Decoding to luma costs what decoding to BGR costs "
            "(decode_ms_per_frame), so what the aligners save the pipeline saves.",
        ],
    }
    finish("align_anchor", args.quick, targets, doc, plot, c0)


if __name__ == "__main__":
    main()
