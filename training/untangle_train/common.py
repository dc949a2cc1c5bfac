"""Shared by the three models: preprocessing, heatmap and angle decoding, seeding, threads,
device, FLOP counting, timing and metrics files.

The preprocessing and the decoders are the contract with the Rust perception process, which
mirrors them line by line; keep them simple and change them only together with it.
"""

import json
import math
import os
import random
import time

import numpy as np
import torch

FRAME_W, FRAME_H = 640, 480
MEAN, STD = 0.5, 0.25
HULK_DECODE_STEP = 4  # the x4 upsampling of HULK's 160 x 120 logits
LOKI_DECODE_STEP = 1


def preprocess(rgb):
    """RGB uint8 [H, W, 3] or [N, H, W, 3] -> float32 [3, H, W] or [N, 3, H, W].

    value = (pixel / 255 - 0.5) / 0.25 in float32, the same for every channel.
    """
    x = (np.asarray(rgb, dtype=np.uint8).astype(np.float32) / np.float32(255.0) - np.float32(MEAN)) / np.float32(STD)
    return np.ascontiguousarray(np.moveaxis(x, -1, -3))


def normalise(pixels01):
    """Float pixels in [0, 1] (a torch tensor, already augmented) -> network input."""
    return (pixels01 - MEAN) / STD


def decode_heatmaps(logits, step):
    """Spatial-softmax logits [C, H, W] -> points [C, 2] (x, y) and confidences [C].

    Per channel, in float64:
    1. (i, j) = argmax over the whole map, the first maximum in row-major order (numpy argmax);
    2. sub-pixel refinement by a parabola through the logits `step` pixels either side, per
       axis: with a = m[j, i - step], b = m[j, i], c = m[j, i + step], the shift is
       dx = step * (a - c) / (2 * (a - 2b + c)) when a - 2b + c < 0 and both neighbours are
       inside the map, else 0; clamped to [-step, step]; likewise dy on the column. The logits of
       a Gaussian peak are a parabola, so this is exact for the trained target's shape;
    3. point = (i + 0.5 + dx, j + 0.5 + dy), the pixel-centre convention of DATASETS.md;
    4. confidence = softmax probability mass in the window of rows j-step..j+step and columns
       i-step..i+step (clipped to the map).
    step = 4 for HULK (its logits are upsampled x4 from 160 x 120), 1 for LOKI (60 x 60).
    """
    logits = np.asarray(logits, dtype=np.float64)
    c, h, w = logits.shape
    points = np.zeros((c, 2))
    conf = np.zeros(c)

    def shift(a, b, c_):
        den = a - 2.0 * b + c_
        if den >= 0.0:
            return 0.0
        return float(np.clip(step * (a - c_) / (2.0 * den), -step, step))

    for k in range(c):
        m = logits[k]
        flat = int(np.argmax(m))
        j, i = divmod(flat, w)
        top = m[j, i]
        dx = shift(m[j, i - step], top, m[j, i + step]) if step <= i < w - step else 0.0
        dy = shift(m[j - step, i], top, m[j + step, i]) if step <= j < h - step else 0.0
        points[k] = (i + 0.5 + dx, j + 0.5 + dy)
        j0, j1 = max(j - step, 0), min(j + step + 1, h)
        i0, i1 = max(i - step, 0), min(i + step + 1, w)
        e = np.exp(m - top)
        conf[k] = e[j0:j1, i0:i1].sum() / e.sum()
    return points, conf


def decode_angle(vec):
    """LOKI's (cos 2θ, sin 2θ) [N, 2], unnormalised -> θ in degrees in [0, 180)."""
    vec = np.asarray(vec, dtype=np.float64)
    return np.mod(np.degrees(np.arctan2(vec[:, 1], vec[:, 0])) / 2.0, 180.0)


def angle_error_deg(a, b):
    """Distance between grasp angles in degrees, on the 180-degree circle (179 vs 1 -> 2)."""
    d = np.mod(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64), 180.0)
    return np.minimum(d, 180.0 - d)


def gaussian_target(points, h, w, sigma):
    """Normalised Gaussians on the pixel-centre grid: points [B, C, 2] -> [B, C, h, w].

    A NaN point gives a NaN map; the losses mask those rows out.
    """
    xs = torch.arange(w, dtype=torch.float32, device=points.device) + 0.5
    ys = torch.arange(h, dtype=torch.float32, device=points.device) + 0.5
    dx = (xs.view(1, 1, 1, w) - points[..., 0, None, None]) ** 2
    dy = (ys.view(1, 1, h, 1) - points[..., 1, None, None]) ** 2
    g = torch.exp(-(dx + dy) / (2.0 * sigma * sigma))
    return g / g.sum(dim=(-2, -1), keepdim=True)


def heatmap_cross_entropy(logits, target, valid):
    """Spatial-softmax cross-entropy per map, averaged over the valid maps only.

    logits, target [B, C, h, w]; valid bool [B, C]. Invalid maps (NaN targets) are replaced by
    zeros before the product so their NaNs cannot reach the gradient.
    """
    logp = torch.log_softmax(logits.flatten(2), dim=-1)
    t = torch.where(valid[..., None], target.flatten(2), torch.zeros_like(logp))
    ce = -(t * logp).sum(-1)
    return (ce * valid).sum() / valid.sum().clamp(min=1)


def seed_all(seed):
    """Same seed for torch, numpy and random, so one command trains the same model."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def setup_threads(n=None):
    """Intra-op threads for torch: the argument, else $UNTANGLE_TRAIN_THREADS, else 2."""
    n = int(n or os.environ.get("UNTANGLE_TRAIN_THREADS", 2))
    torch.set_num_threads(n)
    return n


# glibc's mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
# Freed memory kept, and blocks served from the heap rather than mmap, up to this size.
KEEP_FREED_BYTES = 1 << 30


def keep_freed_memory():
    """Ask glibc's allocator to keep the memory a training step frees for the next step, and to
    serve the step's large tensors (tens of MB each) from its heap: by default each one is an
    mmap whose pages are faulted in and zeroed afresh every step, and the heap's top is trimmed
    back to the system between steps. On this project's 2-core VM a HULK step (batch 16, random
    frames) ran at 0.68 steps a second with it against 0.40 without, one thread beside a
    training run; alone, at 2 threads, 6.2-6.7 against 4.6-6.7: no clear difference
    (2026-12-25). Returns whether the allocator took both settings (False where
    the C library is not glibc: nothing is changed there)."""
    import ctypes
    import ctypes.util
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_TRIM_THRESHOLD, KEEP_FREED_BYTES)) and bool(mallopt(_M_MMAP_THRESHOLD, KEEP_FREED_BYTES))


def pick_device():
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def count_gflops(model, example):
    """GFLOPs per sample of one forward call: 2 x multiply-adds of Conv2d, ConvTranspose2d and
    Linear layers, counted with forward hooks. Pooling, normalisation, activations and resizing
    are not counted."""
    total = [0]

    def conv_hook(mod, inp, out):
        k = mod.kernel_size[0] * mod.kernel_size[1]
        total[0] += out.numel() * (mod.in_channels // mod.groups) * k * 2

    def convt_hook(mod, inp, out):
        k = mod.kernel_size[0] * mod.kernel_size[1]
        total[0] += inp[0].numel() * (mod.out_channels // mod.groups) * k * 2

    def linear_hook(mod, inp, out):
        total[0] += out.numel() * mod.in_features * 2

    hooks = []
    for m in model.modules():
        if isinstance(m, torch.nn.Conv2d):
            hooks.append(m.register_forward_hook(conv_hook))
        elif isinstance(m, torch.nn.ConvTranspose2d):
            hooks.append(m.register_forward_hook(convt_hook))
        elif isinstance(m, torch.nn.Linear):
            hooks.append(m.register_forward_hook(linear_hook))
    with torch.no_grad():
        model(example)
    for h in hooks:
        h.remove()
    return total[0] / example.shape[0] / 1e9


class Timer:
    """Wall time since construction, in seconds."""

    def __init__(self):
        self.start = time.perf_counter()

    def seconds(self):
        return time.perf_counter() - self.start


def percentile(values, q):
    """Percentile of a possibly empty list (NaN when empty), as a plain float for JSON."""
    v = np.asarray(values, dtype=np.float64)
    return float(np.percentile(v, q)) if v.size else math.nan


def write_json(path, obj):
    """Metrics as indented JSON; NaN becomes null so every JSON reader accepts the file."""

    def clean(o):
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, (np.floating, float)):
            return None if not math.isfinite(float(o)) else float(o)
        if isinstance(o, np.integer):
            return int(o)
        if isinstance(o, np.bool_):
            return bool(o)
        return o

    with open(path, "w") as f:
        json.dump(clean(obj), f, indent=2)
        f.write("\n")


def read_json(path):
    with open(path) as f:
        return json.load(f)
