"""Python reference of the Rust perception pipeline, for the Rust equivalence test.

    python -m untangle_train.reference --models DIR --frames DIR --out FILE.json [--threads 2]

Reads every `*.png` in --frames (sorted by file name; RGB, 640 x 480; any other size is an
error, nothing is resized) and runs the shipped ONNX models of --models (hulk.onnx, loki.onnx,
spiderman.onnx, spiderman_ref.png) in ONNX Runtime CPU sessions (`export.session`:
intra-op threads = --threads, 1 inter-op thread, sequential, ORT_ENABLE_ALL). Preprocessing and
decoding use only `common.preprocess`, `common.decode_heatmaps` and `common.decode_angle`.

Per frame:
- HULK, a batch of 1 frame: `decode_heatmaps(heatmaps[0], HULK_DECODE_STEP)` gives 4 points
  (x, y) in frame pixels and 4 confidences, in the order left end, right end, pull, hold.
- LOKI at each of the 4 HULK points, the 4 crops run as one batch [4, 3, 60, 60]. Crop top-left
  (`crop_top_left`): x0 = clamp(round(px - 30), 0, 640 - 60), y0 = clamp(round(py - 30), 0,
  480 - 60) with round = half away from zero as Rust's f64::round (for the values that survive
  the clamp this is floor(v + 0.5), not Python's round-half-to-even), the same as
  datagen/src/generate.rs `crop_frame`; crop = frame[y0:y0 + 60, x0:x0 + 60], then `preprocess`.
  Per crop: `decode_heatmaps(offset_heatmap[k], LOKI_DECODE_STEP)` gives the point in crop
  pixels and its confidence; refined = top_left + point_in_crop; offset = refined - coarse (the
  HULK point); angle_deg = `decode_angle(angle)[k]`, in [0, 180).
- SPiDERMan, a batch of 1 frame: the score (float32 from ORT, written as float64).

SPiDERMan's I_ref (spiderman_ref.png) is scored the same way. Density decisions, in float64 on
the float32 scores: d = score_a - score_b, probability = sigmoid(d) = 1 / (1 + exp(-d)) (for
d < 0 computed as exp(d) / (1 + exp(d)), the same value without overflow), first_denser =
probability > 0.5. For every pair of frames i < j (a = frame i, b = frame j) and for every
frame i against I_ref (a = frame i, b = I_ref).

JSON written to --out (every float is the float64 value, written by Python's shortest
round-trip repr, so it parses back to the same bits):
{
  "keypoints": ["left_end", "right_end", "pull", "hold"],
  "threads": int,
  "frames": [{
      "name": "file name.png",
      "hulk": {"points": [[x, y] x 4], "confidence": [c x 4]},
      "loki": [{                         # one per HULK point, same order
          "coarse": [x, y],              # the HULK point, frame pixels
          "top_left": [x0, y0],          # ints, frame pixels
          "point_in_crop": [cx, cy],     # crop pixels, pixel-centre convention
          "refined": [x0 + cx, y0 + cy],
          "offset": [refined - coarse],
          "angle_deg": θ,
          "confidence": c} x 4],
      "score": s}],
  "ref_score": s_ref,
  "pairs": [{"i": i, "j": j, "probability": p, "first_denser": bool}],   # i < j
  "vs_ref": [{"i": i, "probability": p, "first_denser": bool}]
}
"""

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from .common import (FRAME_H, FRAME_W, HULK_DECODE_STEP, LOKI_DECODE_STEP, decode_angle,
                     decode_heatmaps, preprocess)
from .export import session

CROP = 60
KEYPOINTS = ("left_end", "right_end", "pull", "hold")


def load_frame(path):
    """PNG -> RGB uint8 [480, 640, 3]; a frame of another size is an error."""
    im = Image.open(path).convert("RGB")
    if im.size != (FRAME_W, FRAME_H):
        raise ValueError(f"{path}: {im.size[0]} x {im.size[1]}, expected {FRAME_W} x {FRAME_H}")
    return np.asarray(im, dtype=np.uint8)


def round_half_away(v):
    """Rust's f64::round: nearest integer, halves away from zero (exact: v - floor(v) is exact
    for the magnitudes of frame coordinates)."""
    a = abs(v)
    r = math.floor(a)
    if a - r >= 0.5:
        r += 1
    return math.copysign(r, v)


def crop_top_left(point):
    """Top-left (x0, y0) of the 60 x 60 crop centred on `point` (x, y), clamped into the frame."""
    x0 = min(max(round_half_away(float(point[0]) - CROP / 2), 0.0), float(FRAME_W - CROP))
    y0 = min(max(round_half_away(float(point[1]) - CROP / 2), 0.0), float(FRAME_H - CROP))
    return int(x0), int(y0)


def crop(frame, top_left):
    x0, y0 = top_left
    return frame[y0:y0 + CROP, x0:x0 + CROP]


def sigmoid(d):
    """1 / (1 + exp(-d)) in float64, without overflow for large |d|."""
    if d >= 0.0:
        return 1.0 / (1.0 + math.exp(-d))
    e = math.exp(d)
    return e / (1.0 + e)


def density(score_a, score_b):
    p = sigmoid(float(score_a) - float(score_b))
    return p, p > 0.5


def pair(x):
    return [float(x[0]), float(x[1])]


class Pipeline:
    """The three ONNX Runtime sessions and the reference score."""

    def __init__(self, models, threads):
        models = Path(models)
        self.hulk = session(models / "hulk.onnx", threads)
        self.loki = session(models / "loki.onnx", threads)
        self.spiderman = session(models / "spiderman.onnx", threads)
        self.ref_score = self.score(load_frame(models / "spiderman_ref.png"))

    def score(self, frame):
        (score,) = self.spiderman.run(["score"], {"image": preprocess(frame[None])})
        return float(score[0])

    def frame(self, frame):
        """One RGB frame -> the "hulk", "loki" and "score" entries of its JSON record."""
        (heatmaps,) = self.hulk.run(["heatmaps"], {"image": preprocess(frame[None])})
        points, conf = decode_heatmaps(heatmaps[0], HULK_DECODE_STEP)

        corners = [crop_top_left(p) for p in points]
        crops = preprocess(np.stack([crop(frame, c) for c in corners]))
        angle_vec, offset_maps = self.loki.run(["angle", "offset_heatmap"], {"crop": crops})
        angles = decode_angle(angle_vec)
        loki = []
        for k, (x0, y0) in enumerate(corners):
            (in_crop,), (c,) = decode_heatmaps(offset_maps[k], LOKI_DECODE_STEP)
            refined = (x0 + float(in_crop[0]), y0 + float(in_crop[1]))
            loki.append({
                "coarse": pair(points[k]),
                "top_left": [x0, y0],
                "point_in_crop": pair(in_crop),
                "refined": pair(refined),
                "offset": [refined[0] - float(points[k][0]), refined[1] - float(points[k][1])],
                "angle_deg": float(angles[k]),
                "confidence": float(c),
            })
        return {"hulk": {"points": [pair(p) for p in points], "confidence": [float(c) for c in conf]},
                "loki": loki, "score": self.score(frame)}


def run(models, frames_dir, threads=2):
    """The whole reference as a dict (the JSON layout of the module docstring)."""
    paths = sorted(Path(frames_dir).glob("*.png"), key=lambda p: p.name)
    if not paths:
        raise ValueError(f"no *.png frames in {frames_dir}")
    pipe = Pipeline(models, threads)
    frames = [{"name": p.name, **pipe.frame(load_frame(p))} for p in paths]
    scores = [f["score"] for f in frames]
    pairs = []
    for i in range(len(frames)):
        for j in range(i + 1, len(frames)):
            p, denser = density(scores[i], scores[j])
            pairs.append({"i": i, "j": j, "probability": p, "first_denser": denser})
    vs_ref = []
    for i, s in enumerate(scores):
        p, denser = density(s, pipe.ref_score)
        vs_ref.append({"i": i, "probability": p, "first_denser": denser})
    return {"keypoints": list(KEYPOINTS), "threads": threads, "frames": frames,
            "ref_score": pipe.ref_score, "pairs": pairs, "vs_ref": vs_ref}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description="Python reference of the Rust perception pipeline.")
    p.add_argument("--models", required=True, help="folder with hulk.onnx, loki.onnx, spiderman.onnx, spiderman_ref.png")
    p.add_argument("--frames", required=True, help="folder of RGB 640 x 480 *.png frames")
    p.add_argument("--out", required=True, help="JSON file to write")
    p.add_argument("--threads", type=int, default=2, help="ONNX Runtime intra-op threads")
    args = p.parse_args(argv)
    result = run(args.models, args.frames, args.threads)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w") as f:
        json.dump(result, f, indent=1, allow_nan=False)
        f.write("\n")
    print(f"reference: {len(result['frames'])} frames -> {out}")
    return result


if __name__ == "__main__":
    main()
