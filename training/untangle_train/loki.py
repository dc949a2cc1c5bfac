"""LOKI: grasp angle and recentring offset from a 60 x 60 crop around a HULK keypoint.

Train, export to ONNX, check the export and evaluate it on the val split:
    python -m untangle_train.loki --data data/loki --out models [--max-minutes 20]

The crop is used at frame resolution (the paper resizes it to 200 x 200; its 5 px Gaussian there
is 1.5 px here). The angle is regressed as the doubled-angle vector (cos 2θ, sin 2θ), which is
continuous across the 0/180-degree wrap of a grasp direction.
"""

import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from . import report, trainer
from .augment import photometric
from .common import (LOKI_DECODE_STEP, angle_error_deg, decode_angle, decode_heatmaps,
                     gaussian_target, heatmap_cross_entropy, normalise, percentile, preprocess)
from .data import load_loki, selection_dir, varied_split
from .export import (OutputDiff, compare_heatmap_decodes, export_onnx, new_decode_counts, run_both,
                     session)
from .layers import Residual, conv_bn, up2

CROP = 60
SIGMA = 1.5
NORM_WEIGHT = 0.1

INTERFACE = {
    "inputs": "`crop` float32 [N, 3, 60, 60]: the 60 x 60 frame-pixel crop centred on a keypoint "
              "(crop centre (30, 30) = the keypoint), value = (pixel / 255 - 0.5) / 0.25.",
    "outputs": "`angle` float32 [N, 2]: unnormalised (cos 2θ, sin 2θ) of the grasp angle θ; "
               "`offset_heatmap` float32 [N, 1, 60, 60]: spatial-softmax logits of the grasp point.",
    "architecture": "conv-BN-ReLU trunk at 60, 30, 15 px (16, 32, 48 channels, a dilated residual block at 15 x 15); heatmap head: decoder with additive skips back to 60 x 60 and a 1x1 conv; angle head: a strided conv to 8 x 8, flattened (the layout tells the top strand through the centre from the one below), two linear layers to (cos 2θ, sin 2θ).",
    "decoding": "θ = atan2(s, c) / 2 in degrees, mod 180 into [0, 180), image coordinates (from +x "
                "towards +y). Grasp point: `common.decode_heatmaps` with step 1 (parabola through the neighbours; confidence over 3 x 3); "
                "offset = point - (30, 30), in frame pixels.",
}


class Loki(nn.Module):
    """Normalised crop [N, 3, 60, 60] -> (angle vector [N, 2], offset logits [N, 1, 60, 60])."""

    def __init__(self):
        super().__init__()
        self.s1 = conv_bn(3, 16)
        self.s2 = nn.Sequential(conv_bn(16, 32, 2), conv_bn(32, 32))
        self.s3 = nn.Sequential(conv_bn(32, 48, 2), Residual(48, 2))
        self.lateral = nn.Conv2d(48, 32, 1)
        self.d2 = conv_bn(32, 16)
        self.d1 = conv_bn(16, 16)
        self.heat = nn.Conv2d(16, 1, 1)
        # The angle head keeps the layout (no global pooling): the top strand is the one through
        # the centre, which a pooled feature could not tell from the strand below it.
        self.angle = nn.Sequential(conv_bn(48, 32, 2), nn.Flatten(), nn.Linear(32 * 8 * 8, 64),
                                   nn.ReLU(inplace=True), nn.Linear(64, 2))

    def forward(self, crop):
        f1 = self.s1(crop)
        f2 = self.s2(f1)
        f3 = self.s3(f2)
        y = self.d2(up2(self.lateral(f3)) + f2)
        return self.angle(f3), self.heat(self.d1(up2(y) + f1))


def loki_loss(model, crops, angle_deg, offset, augment):
    """1 - cos(2(θp - θt)) of the normalised vector, a small pull of its norm towards 1, plus the
    heatmap cross-entropy against a Gaussian at (30, 30) + offset."""
    x = crops.float() / 255.0
    if augment:
        x = photometric(x)
    vec, logits = model(normalise(x))
    two = torch.deg2rad(angle_deg) * 2.0
    norm = vec.norm(dim=1).clamp(min=1e-6)
    cos_d = (vec[:, 0] * torch.cos(two) + vec[:, 1] * torch.sin(two)) / norm
    angle_loss = (1.0 - cos_d).mean() + NORM_WEIGHT * ((norm - 1.0) ** 2).mean()
    target = gaussian_target((offset + CROP / 2)[:, None, :], CROP, CROP, SIGMA)
    valid = torch.ones(len(crops), 1, dtype=torch.bool, device=crops.device)
    return angle_loss + heatmap_cross_entropy(logits, target, valid)


def evaluate(model_cpu, onnx_path, crops, angle, offset, sources, threads, batch=64):
    """ORT decodes give the metrics (overall and per source); PyTorch beside them the check."""
    sess = session(onnx_path, threads)
    diff, counts = OutputDiff(), new_decode_counts()
    ang_err, off_err, ang_gap = [], [], []
    for s in range(0, len(crops), batch):
        t, o = run_both(model_cpu, sess, preprocess(crops[s:s + batch]))
        diff.update(t, o)
        ang_err.extend(angle_error_deg(decode_angle(o["angle"]), angle[s:s + batch]))
        ang_gap.extend(angle_error_deg(decode_angle(o["angle"]), decode_angle(t["angle"])))
        for n in range(len(o["angle"])):
            o_pt, _ = decode_heatmaps(o["offset_heatmap"][n], LOKI_DECODE_STEP)
            t_pt, _ = decode_heatmaps(t["offset_heatmap"][n], LOKI_DECODE_STEP)
            compare_heatmap_decodes(t["offset_heatmap"][n], o["offset_heatmap"][n], t_pt, o_pt, counts)
            off_err.append(float(np.hypot(*(o_pt[0] - CROP / 2 - offset[s + n]))))
    ang_err, off_err, src = np.array(ang_err), np.array(off_err), np.array(sources)

    def block(mask):
        return {"crops": int(mask.sum()), "angle_error_median_deg": percentile(ang_err[mask], 50),
                "angle_error_p90_deg": percentile(ang_err[mask], 90),
                "offset_error_median_px": percentile(off_err[mask], 50),
                "offset_error_p90_px": percentile(off_err[mask], 90)}

    evaluation = block(np.ones(len(src), dtype=bool))
    evaluation["per_source"] = {name: block(src == name) for name in sorted(set(sources))}
    outputs = diff.result()
    max_gap = float(np.max(ang_gap)) if ang_gap else 0.0
    check = {"crops": len(crops), "outputs": outputs, "angle_max_diff_deg": max_gap,
             "decoded_offsets": counts,
             "passed": all(v["passed"] for v in outputs.values()) and max_gap <= 0.01 and counts["differ"] == 0}
    return evaluation, check


def targets(ev):
    t = report.target
    return [t("angle error median", ev["angle_error_median_deg"], "<=", 5, " deg"),
            t("offset error median", ev["offset_error_median_px"], "<=", 1.5, " px")]


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    args = trainer.parser("Train, export and evaluate LOKI.", epochs=60, batch_size=64, lr=2e-3).parse_args(argv)
    total, threads, device, out = trainer.start(args)

    train = load_loki(Path(args.data) / "train", args.limit)
    val = load_loki(Path(args.data) / "val", args.limit)
    sel_dir, selected_on = selection_dir(args.data)
    sel = load_loki(sel_dir, args.limit) if selected_on == "select" else val
    tr_c, tr_a, tr_o = (torch.from_numpy(a).to(device) for a in train[:3])
    tr_c = tr_c.permute(0, 3, 1, 2).contiguous()
    # The epoch is chosen on these; the held-out val crops are read only after training.
    va_c, va_a, va_o = (torch.from_numpy(a).to(device) for a in sel[:3])
    va_c = va_c.permute(0, 3, 1, 2).contiguous()
    trainer.log(f"LOKI: {len(tr_c)} train, {len(va_c)} {selected_on} (selection), {len(val[0])} val crops "
                f"on {device}")

    model = trainer.new_model(Loki, args, device)

    def loss_fn(idx):
        i = torch.from_numpy(idx).to(device)
        return loki_loss(model, tr_c[i], tr_a[i], tr_o[i], augment=True)

    def val_fn():
        b = args.batch_size
        losses = [loki_loss(model, va_c[s:s + b], va_a[s:s + b], va_o[s:s + b], False).item() * len(va_c[s:s + b])
                  for s in range(0, len(va_c), b)]
        return {"val_loss": sum(losses) / len(va_c)}

    info = trainer.fit(model, len(tr_c), loss_fn, val_fn, args)
    info.update(device=str(device), seed=args.seed, threads=threads, selected_on=selected_on)
    trainer.save_checkpoint(out / "loki.pt", model, args, info)

    model_cpu = model.cpu().eval()
    example = torch.zeros(1, 3, CROP, CROP)
    export_onnx(model_cpu, example, out / "loki.onnx", "crop", ["angle", "offset_heatmap"])
    evaluation, check = evaluate(model_cpu, out / "loki.onnx", *val, threads)
    varied = varied_split(args.data)
    if varied is not None:
        # The crops of the varied held-out frames: reported, not selected on.
        ev = evaluate(model_cpu, out / "loki.onnx", *load_loki(varied, args.limit), threads)[0]
        evaluation["varied_look"] = {**ev, "targets": targets(ev)}
    return report.finish("loki", argv, out, model_cpu, example,
                         report.data_info(args.data, len(tr_c), len(val[0]), len(va_c)), info, evaluation, check,
                         targets(evaluation), INTERFACE, total.seconds(), batches=(1, 4))


if __name__ == "__main__":
    main()
