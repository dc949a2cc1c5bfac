"""Tiny synthetic datasets in the exact on-disk format of training/DATASETS.md, for the tests
only: a thick coloured polyline "cable" on a noisy table (crossings = its self-intersections),
and LOKI crops of two crossing thick lines. Nothing here resembles the simulator's renders.

    python -m untangle_train.fixtures OUT_DIR      # writes OUT_DIR/{hulk,loki,spiderman}, manifest
"""

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from .common import FRAME_H, FRAME_W


def _table(rng, w, h):
    base = rng.integers(90, 150, size=3)
    noise = rng.normal(0, 8, size=(h, w, 3))
    return Image.fromarray(np.clip(base + noise, 0, 255).astype(np.uint8))


def _polyline(rng, n, margin=60):
    """Random walk of n vertices inside the frame."""
    pts = [rng.uniform([margin, margin], [FRAME_W - margin, FRAME_H - margin])]
    heading = rng.uniform(0, 2 * math.pi)
    while len(pts) < n:
        heading += rng.uniform(-1.8, 1.8)
        step = rng.uniform(60, 140)
        p = pts[-1] + step * np.array([math.cos(heading), math.sin(heading)])
        if margin <= p[0] <= FRAME_W - margin and margin <= p[1] <= FRAME_H - margin:
            pts.append(p)
        else:
            heading += math.pi / 2
    return np.array(pts)


def _cross(a, b, c, d):
    """Do segments ab and cd properly intersect?"""
    def orient(p, q, r):
        return np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))
    return orient(a, b, c) * orient(a, b, d) < 0 and orient(c, d, a) * orient(c, d, b) < 0


def crossings(pts):
    """Self-intersections of a polyline (non-adjacent segment pairs)."""
    n = len(pts) - 1
    return sum(_cross(pts[i], pts[i + 1], pts[j], pts[j + 1]) for i in range(n) for j in range(i + 2, n))


def _draw_cable(img, pts, rng):
    colour = tuple(int(v) for v in rng.integers(0, 256, size=3))
    width = int(rng.integers(7, 12))
    ImageDraw.Draw(img).line([tuple(p - 0.5) for p in pts], fill=colour, width=width, joint="curve")


def _frame(rng, max_vertices):
    """A cable frame: (image, keypoints [4, 2], crossings)."""
    pts = _polyline(rng, int(rng.integers(4, max_vertices + 1)))
    img = _table(rng, FRAME_W, FRAME_H)
    _draw_cable(img, pts, rng)
    ends = sorted([pts[0], pts[-1]], key=lambda p: p[0])
    n = crossings(pts)
    a, b = len(pts) // 3, 2 * len(pts) // 3
    pull = (pts[a] + pts[a + 1]) / 2 if n else np.full(2, np.nan)
    hold = (pts[b] + pts[b + 1]) / 2 if n else np.full(2, np.nan)
    return img, np.array([ends[0], ends[1], pull, hold], dtype=np.float32), n


def _loki_crop(rng):
    """Two thick lines crossing near the centre; the top one passes through the grasp point."""
    img = _table(rng, 60, 60)
    draw = ImageDraw.Draw(img)
    offset = rng.uniform(-6, 6, size=2)
    grasp = 30 + offset
    bottom_dir = rng.uniform(0, math.pi)
    top_dir = bottom_dir + rng.uniform(math.pi / 4, 3 * math.pi / 4)
    for centre, direction, top in ((grasp + rng.uniform(-3, 3, 2), bottom_dir, False), (grasp, top_dir, True)):
        u = 60 * np.array([math.cos(direction), math.sin(direction)])
        seg = [tuple(centre - u - 0.5), tuple(centre + u - 0.5)]
        colour = tuple(int(v) for v in rng.integers(0, 256, size=3))
        if top:
            draw.line(seg, fill=(20, 20, 20), width=12)
        draw.line(seg, fill=colour, width=9)
    angle = (90.0 + math.degrees(top_dir)) % 180.0
    return img, angle, offset


SPLITS = ("train", "val", "select")


def write_dataset(root, seed=0, hulk=(12, 4), loki=(64, 16), spiderman=(16, 8)):
    """Write root/{hulk,loki,spiderman}/{train,val,select} (select as many as val),
    spiderman/ref.png and manifest.json."""
    root = Path(root)
    rng = np.random.default_rng(seed)
    for split, n in zip(SPLITS, (*hulk, hulk[1])):
        d = root / "hulk" / split
        (d / "images").mkdir(parents=True, exist_ok=True)
        (d / "keypoints").mkdir(exist_ok=True)
        with open(d / "meta.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["index", "tier", "seed", "step", "view", "crossings"])
            for k in range(n):
                img, kp, c = _frame(rng, 8)
                img.save(d / "images" / f"{k:05d}.png")
                np.save(d / "keypoints" / f"{k:05d}.npy", kp)
                w.writerow([k, 1, seed, 0, k, c])
    for split, n in zip(SPLITS, (*loki, loki[1])):
        d = root / "loki" / split
        (d / "crops").mkdir(parents=True, exist_ok=True)
        with open(d / "labels.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["index", "angle_deg", "offset_x", "offset_y", "source"])
            for k in range(n):
                img, angle, off = _loki_crop(rng)
                img.save(d / "crops" / f"{k:05d}.png")
                w.writerow([k, f"{angle:.4f}", f"{off[0]:.4f}", f"{off[1]:.4f}", ("cylinders", "frame")[k % 2]])
    for split, n in zip(SPLITS, (*spiderman, spiderman[1])):
        d = root / "spiderman" / split
        (d / "images").mkdir(parents=True, exist_ok=True)
        with open(d / "meta.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["index", "crossings", "tier", "seed", "step"])
            for k in range(n):
                img, _, c = _frame(rng, 14)
                img.save(d / "images" / f"{k:05d}.png")
                w.writerow([k, c, 1, seed, 0])
    while True:
        pts = _polyline(rng, 5)
        if crossings(pts) == 1:
            break
    ref = _table(rng, FRAME_W, FRAME_H)
    _draw_cable(ref, pts, rng)
    ref.save(root / "spiderman" / "ref.png")
    manifest = {"generator": "untangle_train.fixtures", "preset": "fixture", "seed": seed,
                "counts": {"hulk": list(hulk), "loki": list(loki), "spiderman": list(spiderman)}}
    (root / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return root


if __name__ == "__main__":
    write_dataset(sys.argv[1])
