"""Readers of the datasets described in training/DATASETS.md, plus the authors' HULK layout
(images/%05d.jpg with keypoints/%05d.npy and no split), which the HULK trainer fine-tunes on.

Frames of another size than 640 x 480 are resized to it and their keypoints scaled, so every
model sees the camera's frame geometry.
"""

import csv
from pathlib import Path

import numpy as np
from PIL import Image

from .common import FRAME_H, FRAME_W, read_json

IMAGE_EXTS = (".png", ".jpg", ".jpeg")


def load_rgb(path, size=(FRAME_W, FRAME_H)):
    """Image file -> (RGB uint8 [H, W, 3] of `size` (w, h), (sx, sy) scale applied)."""
    im = Image.open(path).convert("RGB")
    scale = (1.0, 1.0)
    if size is not None and im.size != size:
        scale = (size[0] / im.size[0], size[1] / im.size[1])
        im = im.resize(size, Image.BILINEAR)
    return np.asarray(im, dtype=np.uint8), scale


def pooled_sum(rgb, k):
    """Sum of each k x k block per channel: uint8 [H, W, 3] -> int16 [3, H/k, W/k] (exact for
    k <= 4), so a training cache of it equals AvgPool2d(k) of the full frame up to rounding."""
    h, w = rgb.shape[:2]
    blocks = rgb.reshape(h // k, k, w // k, k, 3)
    return np.ascontiguousarray(blocks.sum(axis=(1, 3), dtype=np.int16).transpose(2, 0, 1))


def find_manifest(data_dir):
    """The generator's manifest.json in the dataset dir or its parent, or None."""
    for p in (Path(data_dir) / "manifest.json", Path(data_dir).parent / "manifest.json"):
        if p.is_file():
            return read_json(p)
    return None


def _image_files(d):
    return sorted(p for p in (Path(d) / "images").iterdir() if p.suffix.lower() in IMAGE_EXTS)


def hulk_items(data_dir, limit=0):
    """(train, val) lists of (image path, keypoints path).

    A dir with train/ and val/ is the generator's split; any other dir is read as one folder of
    the authors' layout and every 10th frame (positions 9, 19, ...) is held out for validation.
    `limit` > 0 keeps the first `limit` items of each split.
    """
    data_dir = Path(data_dir)

    def items(d):
        return [(p, Path(d) / "keypoints" / (p.stem + ".npy")) for p in _image_files(d)]

    if (data_dir / "train").is_dir():
        train, val = items(data_dir / "train"), items(data_dir / "val")
    else:
        every = items(data_dir)
        val = every[9::10]
        train = [it for k, it in enumerate(every) if k % 10 != 9]
    if limit:
        train, val = train[:limit], val[:limit]
    return train, val


def varied_split(data_dir):
    """The held-out split in the varied look (`val_varied/`, written by the generator beside
    `val/`: the same states, as a real camera could differ from the renderer), or None."""
    d = Path(data_dir) / "val_varied"
    return d if d.is_dir() else None


def selection_dir(data_dir):
    """(folder, name) of the split the trainers choose their epoch on: the generator's `select/`
    (seeds 901-906, neither trained on nor held out), so that the held-out `val/` figures judge a
    model without having chosen it. A dataset without one (the authors' layout, or one rendered
    before it) selects on `val/`, and the model's card says so."""
    d = Path(data_dir)
    if (d / "select").is_dir():
        return d / "select", "select"
    return d / "val", "val"


def hulk_split_items(split_dir, limit=0):
    """(image path, keypoints path) of one split folder of the generator's layout."""
    split_dir = Path(split_dir)
    items = [(p, split_dir / "keypoints" / (p.stem + ".npy")) for p in _image_files(split_dir)]
    return items[:limit] if limit else items


def hulk_frame(item, order):
    """One HULK example: (RGB uint8 [480, 640, 3], keypoints float32 [4, 2] in our row order).

    `order[k]` is the file's row holding our keypoint k (left end, right end, pull, hold).
    """
    rgb, (sx, sy) = load_rgb(item[0])
    kp = np.load(item[1]).astype(np.float32).reshape(-1, 2)[list(order)]
    kp = kp * np.array([sx, sy], dtype=np.float32)
    return rgb, kp


def pooled_mean(rgb, k):
    """Mean of each k x k block per channel, rounded: uint8 [H, W, 3] -> uint8 [3, H/k, W/k].
    HULK's training cache: AvgPool2d(k) of the frame within half a grey level, at half the
    memory of the exact sums (40,000 frames at 2 x 2 fit in 9.2 GB, not 18.4)."""
    s = pooled_sum(rgb, k).astype(np.int32)
    n = k * k
    return ((s + n // 2) // n).astype(np.uint8)


def _hulk_pooled_one(args):
    item, order = args
    rgb, kp = hulk_frame(item, order)
    return pooled_mean(rgb, 2), kp


def load_hulk_pooled(items, order, workers=1):
    """All frames of a split as 2 x 2 pooled means uint8 [N, 3, 240, 320] and keypoints
    float32 [N, 4, 2]: a quarter of the memory of the frames, and the first layer of HULK.
    `workers` > 1 decodes the image files in that many processes (PNG decoding is what
    loading costs: 12 of the 60 minutes of a full HULK run in one process)."""
    pooled = np.zeros((len(items), 3, FRAME_H // 2, FRAME_W // 2), dtype=np.uint8)
    kps = np.zeros((len(items), 4, 2), dtype=np.float32)
    jobs = ((item, order) for item in items)
    if workers > 1 and len(items) > 1:
        import multiprocessing
        # fork: the workers inherit the item list and touch only numpy and PIL, never torch.
        with multiprocessing.get_context("fork").Pool(workers) as pool:
            for n, (x, kp) in enumerate(pool.imap(_hulk_pooled_one, jobs, chunksize=64)):
                pooled[n], kps[n] = x, kp
    else:
        for n, (x, kp) in enumerate(map(_hulk_pooled_one, jobs)):
            pooled[n], kps[n] = x, kp
    return pooled, kps


def _rows(csv_path, limit):
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    return rows[:limit] if limit else rows


def load_loki(split_dir, limit=0):
    """LOKI split -> crops uint8 [N, 60, 60, 3], angle_deg [N], offset [N, 2], sources [N]."""
    split_dir = Path(split_dir)
    rows = _rows(split_dir / "labels.csv", limit)
    crops = np.stack([load_rgb(split_dir / "crops" / f"{int(r['index']):05d}.png", None)[0] for r in rows])
    angle = np.array([float(r["angle_deg"]) for r in rows], dtype=np.float32)
    offset = np.array([[float(r["offset_x"]), float(r["offset_y"])] for r in rows], dtype=np.float32)
    sources = [r["source"] for r in rows]
    return crops, angle, offset, sources


def spiderman_items(split_dir, limit=0):
    """SPiDERMan split -> (image paths, crossings int64 [N])."""
    split_dir = Path(split_dir)
    rows = _rows(split_dir / "meta.csv", limit)
    paths = [split_dir / "images" / f"{int(r['index']):05d}.png" for r in rows]
    return paths, np.array([int(r["crossings"]) for r in rows], dtype=np.int64)


def load_spiderman_pooled(paths, k):
    """Frames as k x k pooled sums int16 [N, 3, 480/k, 640/k], SPiDERMan's first layer."""
    out = np.zeros((len(paths), 3, FRAME_H // k, FRAME_W // k), dtype=np.int16)
    for n, p in enumerate(paths):
        out[n] = pooled_sum(load_rgb(p)[0], k)
    return out
