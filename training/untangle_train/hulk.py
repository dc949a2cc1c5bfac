"""HULK: four keypoint heatmaps (left end, right end, pull, hold) from one 640 x 480 frame.

Train, export to ONNX, check the export and evaluate it on the val split:
    python -m untangle_train.hulk --data data/hulk --out models [--max-minutes 60]

The network pools the frame 2 x 2, runs a small U-Net (strides to 1/16 of the pooled frame,
dilated residual blocks there so the receptive field spans the frame: pull and hold depend on
the whole knot), decodes with skips to 120 x 160 and upsamples the logits x4 inside the model.
Training skips the pooling (it caches pooled frames) and the upsampling (the loss is on the
120 x 160 logits).
"""

import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from . import report, trainer
from .augment import photometric
from .common import (FRAME_H, FRAME_W, HULK_DECODE_STEP, decode_heatmaps, gaussian_target,
                     heatmap_cross_entropy, normalise, percentile, preprocess)
from .data import hulk_frame, hulk_items, hulk_split_items, load_hulk_pooled, selection_dir, varied_split
from .export import (OutputDiff, compare_heatmap_decodes, export_onnx, new_decode_counts, run_both,
                     session)
from .layers import Residual, conv_bn, up2

KEYPOINTS = ("left_end", "right_end", "pull", "hold")
# What the card says of the training frames' augmentation (hulk_loss).
AUGMENTATION = ("photometric (colour, contrast, blur, noise: `augment.photometric`) and half of "
                "each batch mirrored top to bottom with its keypoints (`hulk.flip_vertically`)")
SIGMA_LOW = 2.0  # the paper's 8 px Gaussian, at 1/4 resolution
# The sizes of the network (`--size`): encoder channels per stride and the dilations of the
# residual blocks at the coarsest level, where pull and hold, global properties of the knot,
# are decided. "s" is the round-one model; the larger ones spend the budget there.
SIZES = {
    "s": ((16, 24, 48, 64), (1, 2, 4)),
    "m": ((16, 32, 64, 96), (1, 2, 4, 8, 1, 2)),
    "l": ((24, 32, 64, 128), (1, 2, 4, 8, 1, 2, 4, 8)),
}


def architecture(size):
    """The model card's words for the network of `size`."""
    (c1, c2, c3, c4), dilations = SIZES[size]
    return (f"size {size}: AvgPool 2x2 to 320 x 240; U-Net of conv-BN-ReLU: encoder {c1}, {c2}, {c3}, "
            f"{c4} channels at strides 2-16 of the pooled frame, {len(dilations)} residual blocks "
            f"(dilations {', '.join(map(str, dilations))}) at 20 x 15, decoder with additive skips to "
            "160 x 120, 1x1 conv to 4 logits maps, bilinear x4 upsampling to 640 x 480 inside the model.")

INTERFACE = {
    "inputs": "`image` float32 [N, 3, 480, 640]: RGB frame, value = (pixel / 255 - 0.5) / 0.25.",
    "outputs": "`heatmaps` float32 [N, 4, 480, 640]: spatial-softmax logits per channel, "
               "channels left end, right end, pull, hold.",
    "decoding": "Per channel: argmax over the 640 x 480 map (first maximum in row-major order), "
                "then a parabola through the logits 4 px either side per axis for the sub-pixel "
                "shift, at pixel centres (i + 0.5, j + 0.5); confidence = softmax mass in the "
                "9 x 9 window around the argmax (`common.decode_heatmaps`, step 4).",
}


class HulkBody(nn.Module):
    """Pooled, normalised frame [N, 3, 240, 320] -> four logits maps [N, 4, 120, 160]."""

    def __init__(self, size="s"):
        super().__init__()
        channels, dilations = SIZES[size]
        c1, c2, c3, c4 = channels
        self.e1 = conv_bn(3, c1, 2)
        self.e2 = nn.Sequential(conv_bn(c1, c2, 2), conv_bn(c2, c2))
        self.e3 = nn.Sequential(conv_bn(c2, c3, 2), conv_bn(c3, c3))
        self.e4 = nn.Sequential(conv_bn(c3, c4, 2), *(Residual(c4, d) for d in dilations))
        self.lateral = nn.Conv2d(c4, c3, 1)
        self.d3 = conv_bn(c3, c2)
        self.d2 = conv_bn(c2, c1)
        self.d1 = conv_bn(c1, c1)
        self.head = nn.Conv2d(c1, len(KEYPOINTS), 1)

    def forward(self, x):
        s1 = self.e1(x)
        s2 = self.e2(s1)
        s3 = self.e3(s2)
        y = self.d3(up2(self.lateral(self.e4(s3))) + s3)
        y = self.d2(up2(y) + s2)
        return self.head(self.d1(up2(y) + s1))


class Hulk(nn.Module):
    """The shipped model: preprocessed full frame in, full-resolution logits out."""

    def __init__(self, size="s"):
        super().__init__()
        self.pool = nn.AvgPool2d(2)
        self.body = HulkBody(size)

    def forward(self, image):
        return F.interpolate(self.body(self.pool(image)), scale_factor=4, mode="bilinear", align_corners=False)


def flip_vertically(x, keypoints):
    """Half of the batch mirrored top to bottom, its keypoints with it: the one geometric
    augmentation that keeps every label right. The left end stays the one with the smaller
    image x, over and under stay (the camera looks down the table's normal), and the pull and
    hold, traced from the same end, land on the mirrored points. A horizontal mirror or a
    rotation could swap which end is the left one, and with it the whole trace."""
    flip = torch.rand(x.shape[0], device=x.device) < 0.5
    if not flip.any():
        return x, keypoints
    x, keypoints = x.clone(), keypoints.clone()
    x[flip] = x[flip].flip(-2)
    keypoints[flip, :, 1] = FRAME_H - keypoints[flip, :, 1]
    return x, keypoints


def hulk_loss(body, pooled, keypoints, augment):
    """Cross-entropy of the 120 x 160 logits against Gaussians at the keypoints / 4; NaN rows
    (keypoint absent) are masked out. `pooled`: the 2 x 2 pooled means, uint8."""
    x = pooled.float() / 255.0
    if augment:
        x, keypoints = flip_vertically(x, keypoints)
        x = photometric(x)
    logits = body(normalise(x))
    h, w = logits.shape[-2:]
    target = gaussian_target(keypoints / 4.0, h, w, SIGMA_LOW)
    valid = torch.isfinite(keypoints).all(dim=-1)
    return heatmap_cross_entropy(logits, target, valid)


def pull_hold_hits(body, pooled, keypoints):
    """Pull and hold peaks of the 120 x 160 logits within 10 px of the labels: (hits, labelled),
    each [2] for pull and hold. What the model is selected by (the decode's sub-pixel refinement
    moves a peak by under a cell, 4 px)."""
    logits = body(normalise(pooled.float() / 255.0))[:, 2:4].float()
    n, c, h, w = logits.shape
    idx = logits.reshape(n, c, h * w).argmax(dim=-1)
    peak = torch.stack(((idx % w).float() + 0.5, (idx // w).float() + 0.5), dim=-1) * 4.0
    truth = keypoints[:, 2:4]
    labelled = torch.isfinite(truth).all(dim=-1)
    error = torch.linalg.vector_norm(peak - torch.nan_to_num(truth), dim=-1)
    hits = (labelled & (error <= 10.0)).sum(dim=0)
    return hits, labelled.sum(dim=0)


def evaluate(model_cpu, onnx_path, items, order, threads, batch=4):
    """One pass over the val frames through ORT and PyTorch: the ORT decodes give the metrics,
    the pair gives the export check."""
    sess = session(onnx_path, threads)
    diff, counts = OutputDiff(), new_decode_counts()
    errors = []
    for s in range(0, len(items), batch):
        frames, kps = zip(*(hulk_frame(it, order) for it in items[s:s + batch]))
        t, o = run_both(model_cpu, sess, preprocess(np.stack(frames)))
        diff.update(t, o)
        for n, kp in enumerate(kps):
            o_pts, _ = decode_heatmaps(o["heatmaps"][n], HULK_DECODE_STEP)
            t_pts, _ = decode_heatmaps(t["heatmaps"][n], HULK_DECODE_STEP)
            compare_heatmap_decodes(t["heatmaps"][n], o["heatmaps"][n], t_pts, o_pts, counts)
            errors.append(np.hypot(*(o_pts - kp).T))
    err = np.array(errors).reshape(-1, 4)  # NaN where the keypoint is absent
    ends = err[:, :2][np.isfinite(err[:, :2])]
    pull, hold = err[:, 2][np.isfinite(err[:, 2])], err[:, 3][np.isfinite(err[:, 3])]
    both = err[np.isfinite(err[:, 2]) & np.isfinite(err[:, 3])][:, 2:]
    evaluation = {
        "frames": len(items),
        "endpoint_error_median_px": percentile(ends, 50),
        "endpoint_error_p90_px": percentile(ends, 90),
        "pull_frames": int(pull.size),
        "pull_within_10px_rate": float(np.mean(pull <= 10)) if pull.size else float("nan"),
        "pull_error_median_px": percentile(pull, 50),
        "hold_frames": int(hold.size),
        "hold_within_10px_rate": float(np.mean(hold <= 10)) if hold.size else float("nan"),
        "hold_error_median_px": percentile(hold, 50),
        "both_within_10px_rate": float(np.mean((both <= 10).all(axis=1))) if len(both) else float("nan"),
    }
    outputs = diff.result()
    check = {"frames": len(items), "outputs": outputs, "decoded_points": counts,
             "passed": all(v["passed"] for v in outputs.values()) and counts["differ"] == 0}
    return evaluation, check


def targets(ev):
    t = report.target
    return [
        t("endpoint error median", ev["endpoint_error_median_px"], "<=", 3, " px"),
        t("endpoint error p90", ev["endpoint_error_p90_px"], "<=", 10, " px"),
        t("pull within 10 px", ev["pull_within_10px_rate"], ">=", 0.85),
        t("hold within 10 px", ev["hold_within_10px_rate"], ">=", 0.85),
    ]


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    p = trainer.parser("Train, export and evaluate HULK.", epochs=40, batch_size=16, lr=2e-3)
    p.add_argument("--size", choices=sorted(SIZES), default="s",
                   help="network size (SIZES): encoder widths and coarse-level residual blocks")
    p.add_argument("--keypoint-order", default="0,1,2,3",
                   help="row of the keypoint files holding our left end, right end, pull, hold")
    args = p.parse_args(argv)
    order = [int(v) for v in args.keypoint_order.split(",")]
    if sorted(order) != [0, 1, 2, 3]:
        p.error("--keypoint-order must be a permutation of 0,1,2,3")
    total, threads, device, out = trainer.start(args)

    train_items, val_items = hulk_items(args.data, args.limit)
    sel_dir, selected_on = selection_dir(args.data)
    sel_items = hulk_split_items(sel_dir, args.limit) if selected_on == "select" else val_items
    if not train_items or not val_items or not sel_items:
        raise SystemExit(f"HULK: no train, val or select frames under {args.data}")
    tr_x, tr_kp = (torch.from_numpy(a).to(device) for a in load_hulk_pooled(train_items, order, threads))
    # The epoch is chosen on these; the held-out val frames are read only after training.
    va_x, va_kp = (torch.from_numpy(a).to(device) for a in load_hulk_pooled(sel_items, order, threads))
    trainer.log(f"HULK: {len(train_items)} train, {len(sel_items)} {selected_on} (selection), "
                f"{len(val_items)} val frames on {device}")

    model = trainer.new_model(lambda: Hulk(args.size), args, device)

    def loss_fn(idx):
        i = torch.from_numpy(idx).to(device)
        return hulk_loss(model.body, tr_x[i], tr_kp[i], augment=True)

    def val_fn():
        b = args.batch_size
        losses, hits, labelled = [], torch.zeros(2), torch.zeros(2)
        for s in range(0, len(va_x), b):
            x, kp = va_x[s:s + b], va_kp[s:s + b]
            losses.append(hulk_loss(model.body, x, kp, False).item() * len(x))
            h, n = pull_hold_hits(model.body, x, kp)
            hits, labelled = hits + h.cpu(), labelled + n.cpu()
        rates = hits / labelled.clamp(min=1)
        # Selected by the targets' measure, not the loss: the cross-entropy rises as soon as
        # the model grows confident, well before pull and hold stop improving.
        return {"val_loss": sum(losses) / len(va_x), "val_pull_10px": float(rates[0]),
                "val_hold_10px": float(rates[1]), "select": float(rates.mean())}

    train = trainer.fit(model, len(tr_x), loss_fn, val_fn, args)
    train.update(device=str(device), seed=args.seed, threads=threads, selected_on=selected_on,
                 augmentation=AUGMENTATION)
    trainer.save_checkpoint(out / "hulk.pt", model, args, train)

    model_cpu = model.cpu().eval()
    example = torch.zeros(1, 3, FRAME_H, FRAME_W)
    export_onnx(model_cpu, example, out / "hulk.onnx", "image", ["heatmaps"])
    evaluation, check = evaluate(model_cpu, out / "hulk.onnx", val_items, order, threads)
    varied = varied_split(args.data)
    if varied is not None:
        # The same held-out states as a real camera could show them: reported, not selected on.
        ev = evaluate(model_cpu, out / "hulk.onnx", hulk_split_items(varied, args.limit), order, threads)[0]
        evaluation["varied_look"] = {**ev, "targets": targets(ev)}
    return report.finish("hulk", argv, out, model_cpu, example,
                         report.data_info(args.data, len(train_items), len(val_items), len(sel_items)), train, evaluation,
                         check, targets(evaluation), {**INTERFACE, "architecture": architecture(args.size)},
                         total.seconds())


if __name__ == "__main__":
    main()
