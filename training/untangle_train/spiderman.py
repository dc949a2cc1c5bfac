"""SPiDERMan: a density score per frame; d(I1, I2) = sigmoid(score1 - score2) is the
probability that I1 is denser (has more crossings) than I2.

Train, export to ONNX, check the export and evaluate it on the val split:
    python -m untangle_train.spiderman --data data/spiderman --out models [--max-minutes 20]

Siamese by construction: one network scores each image, so the planner scores a frame once
and compares it with any keyframe or the reference I_ref (copied next to the model as
spiderman_ref.png, its score in the metrics). The network pools 4 x 4 (the 13 px cable stays
3 px wide), runs one convolution at that resolution and three strided ones down to 1/32 of the
frame, averages globally (a count of local crossing features, the image size being fixed) and
maps to one number.
"""

import shutil
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from . import report, trainer
from .augment import photometric
from .common import FRAME_H, FRAME_W, normalise, preprocess
from .data import load_rgb, load_spiderman_pooled, selection_dir, spiderman_items, varied_split
from .export import OutputDiff, export_onnx, run_both, session
from .layers import conv_bn

AUX_WEIGHT = 0.05
# Input resolutions (`--size`): the frame's average pooling, and the first convolution's stride
# that brings it back to 160 x 120. "s" is round one's; "hr" sees the frame at 320 x 240, where
# a crossing hidden in a tight knot is still a few pixels wide, for about the same compute.
SIZES = {"s": (4, 1), "hr": (2, 2)}

INTERFACE = {
    "inputs": "`image` float32 [N, 3, 480, 640]: RGB frame, value = (pixel / 255 - 0.5) / 0.25.",
    "outputs": "`score` float32 [N]: density score, larger = denser.",
    "decoding": "d(I1, I2) = sigmoid(score(I1) - score(I2)); I1 is denser when d > 0.5, i.e. "
                "score(I1) > score(I2). Untangled test: compare with the score of "
                "spiderman_ref.png (a knot-free cable with one crossing), recorded in the metrics.",
}


def architecture(size):
    """The model card's words for the network of `size`."""
    pool, stride = SIZES[size]
    return (f"size {size}: siamese: one score per image, so past keyframes' scores are cached; AvgPool "
            f"{pool}x{pool} to {640 // pool} x {480 // pool}, a conv-BN-ReLU of stride {stride} to 160 x 120 "
            "then three at stride 2 (8, 16, 32, 48 channels), global average pooling, a linear layer to "
            "the score.")


class SpidermanBody(nn.Module):
    """Pooled, normalised frame [N, 3, 480 / pool, 640 / pool] -> score [N]."""

    def __init__(self, size="s"):
        super().__init__()
        stride = SIZES[size][1]
        self.features = nn.Sequential(conv_bn(3, 8, stride), conv_bn(8, 16, 2), conv_bn(16, 32, 2), conv_bn(32, 48, 2))
        self.fc = nn.Linear(48, 1)

    def forward(self, x):
        return self.fc(self.features(x).mean(dim=(2, 3)))[:, 0]


class Spiderman(nn.Module):
    """The shipped model: preprocessed full frame in, score out."""

    def __init__(self, size="s"):
        super().__init__()
        self.pool = nn.AvgPool2d(SIZES[size][0])
        self.body = SpidermanBody(size)

    def forward(self, image):
        return self.body(self.pool(image))


def rank_loss(scores, crossings):
    """RankNet over every ordered pair of the batch with different crossing counts (target 1
    when the first has more), plus a small regression of the score towards the count, which
    keeps scores on one scale across batches."""
    diff = scores[:, None] - scores[None, :]
    gap = crossings[:, None] - crossings[None, :]
    mask = gap != 0
    rank = F.binary_cross_entropy_with_logits(diff[mask], (gap[mask] > 0).float()) if mask.any() else diff.sum() * 0
    return rank + AUX_WEIGHT * F.smooth_l1_loss(scores, crossings.float())


def spiderman_loss(body, pooled_sum, crossings, augment, pool):
    x = pooled_sum.float() / (pool * pool * 255.0)
    if augment:
        x = photometric(x)
    return rank_loss(body(normalise(x)), crossings)


def pair_accuracy(scores, crossings):
    """Accuracy of the decision d > 0.5 over all unordered pairs with different counts."""
    i, j = np.triu_indices(len(scores), k=1)
    gap = crossings[i] - crossings[j]
    keep = gap != 0
    i, j, gap = i[keep], j[keep], gap[keep]
    correct = (scores[i] > scores[j]) == (gap > 0)

    def rate(mask):
        return {"pairs": int(mask.sum()), "accuracy": float(correct[mask].mean()) if mask.any() else float("nan")}

    return {"overall": rate(np.ones_like(correct)), "delta_1": rate(np.abs(gap) == 1),
            "delta_ge_2": rate(np.abs(gap) >= 2)}


def evaluate(model_cpu, onnx_path, paths, crossings, ref_path, threads, batch=8):
    """ORT scores of every val frame and of I_ref give the metrics; PyTorch beside them the check
    (outputs, and every pair decision identical unless the two scores tie within the noise)."""
    sess = session(onnx_path, threads)
    diff = OutputDiff()
    t_scores, o_scores = [], []
    for s in range(0, len(paths), batch):
        frames = np.stack([load_rgb(p)[0] for p in paths[s:s + batch]])
        t, o = run_both(model_cpu, sess, preprocess(frames))
        diff.update(t, o)
        t_scores.extend(t["score"])
        o_scores.extend(o["score"])
    t_ref, o_ref = run_both(model_cpu, sess, preprocess(load_rgb(ref_path)[0][None]))
    diff.update(t_ref, o_ref)
    ts, os_ = np.array(t_scores, dtype=np.float64), np.array(o_scores, dtype=np.float64)
    noise = max(v["max_abs_diff"] for v in diff.result().values())

    i, j = np.triu_indices(len(ts), k=1)
    keep = crossings[i] != crossings[j]
    i, j = i[keep], j[keep]
    flips = (ts[i] > ts[j]) != (os_[i] > os_[j])
    ties = int((flips & (np.abs(ts[i] - ts[j]) <= 2 * noise)).sum())

    ref = float(o_ref["score"][0])
    not_one = crossings != 1
    evaluation = {
        "frames": len(paths),
        "pairs": pair_accuracy(os_, crossings),
        "ref_score": ref,
        "ref_score_torch": float(t_ref["score"][0]),
        "denser_than_ref_accuracy": float(((os_ > ref) == (crossings > 1))[not_one].mean()) if not_one.any() else float("nan"),
        "score_mean_by_crossings": {int(c): float(os_[crossings == c].mean()) for c in np.unique(crossings)},
    }
    outputs = diff.result()
    check = {"frames": len(paths), "outputs": outputs,
             "decisions": {"pairs": int(len(i)), "identical": int(len(i) - flips.sum()), "ties": ties,
                           "differ": int(flips.sum()) - ties},
             "passed": all(v["passed"] for v in outputs.values()) and int(flips.sum()) == ties}
    return evaluation, check


def targets(ev):
    t = report.target
    return [t("pair accuracy, crossings differ by >= 2", ev["pairs"]["delta_ge_2"]["accuracy"], ">=", 0.97),
            t("pair accuracy, crossings differ by 1", ev["pairs"]["delta_1"]["accuracy"], ">=", 0.85)]


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    p = trainer.parser("Train, export and evaluate SPiDERMan.", epochs=40, batch_size=32, lr=2e-3)
    p.add_argument("--size", choices=sorted(SIZES), default="s", help="input resolution (SIZES)")
    args = p.parse_args(argv)
    pool = SIZES[args.size][0]
    total, threads, device, out = trainer.start(args)
    ref_path = Path(args.data) / "ref.png"
    if not ref_path.is_file():
        raise SystemExit(f"SPiDERMan: the reference image {ref_path} is missing")

    tr_paths, tr_c = spiderman_items(Path(args.data) / "train", args.limit)
    va_paths, va_c = spiderman_items(Path(args.data) / "val", args.limit)
    sel_dir, selected_on = selection_dir(args.data)
    se_paths, se_c = spiderman_items(sel_dir, args.limit) if selected_on == "select" else (va_paths, va_c)
    tr_x = torch.from_numpy(load_spiderman_pooled(tr_paths, pool)).to(device)
    # The epoch is chosen on these; the held-out val frames are read only after training.
    se_x = torch.from_numpy(load_spiderman_pooled(se_paths, pool)).to(device)
    tr_ct, se_ct = torch.from_numpy(tr_c).to(device), torch.from_numpy(se_c).to(device)
    trainer.log(f"SPiDERMan: {len(tr_paths)} train, {len(se_paths)} {selected_on} (selection), "
                f"{len(va_paths)} val frames on {device}")

    model = trainer.new_model(lambda: Spiderman(args.size), args, device)

    def loss_fn(idx):
        i = torch.from_numpy(idx).to(device)
        return spiderman_loss(model.body, tr_x[i], tr_ct[i], augment=True, pool=pool)

    def val_fn():
        scores = torch.cat([model.body(normalise(se_x[s:s + 64].float() / (pool * pool * 255.0)))
                            for s in range(0, len(se_x), 64)]).float()
        acc = pair_accuracy(scores.cpu().numpy(), se_c)["overall"]["accuracy"]
        return {"val_loss": rank_loss(scores, se_ct).item(), "val_pair_accuracy": acc}

    info = trainer.fit(model, len(tr_x), loss_fn, val_fn, args)
    info.update(device=str(device), seed=args.seed, threads=threads, selected_on=selected_on)
    trainer.save_checkpoint(out / "spiderman.pt", model, args, info)

    model_cpu = model.cpu().eval()
    example = torch.zeros(1, 3, FRAME_H, FRAME_W)
    export_onnx(model_cpu, example, out / "spiderman.onnx", "image", ["score"])
    shutil.copyfile(ref_path, out / "spiderman_ref.png")
    evaluation, check = evaluate(model_cpu, out / "spiderman.onnx", va_paths, va_c, ref_path, threads)
    varied = varied_split(args.data)
    if varied is not None:
        # The varied held-out frames: reported, not selected on.
        ev = evaluate(model_cpu, out / "spiderman.onnx", *spiderman_items(varied, args.limit), ref_path,
                      threads)[0]
        evaluation["varied_look"] = {**ev, "targets": targets(ev)}
    return report.finish("spiderman", argv, out, model_cpu, example,
                         report.data_info(args.data, len(tr_paths), len(va_paths), len(se_paths)), info, evaluation, check,
                         targets(evaluation), {**INTERFACE, "architecture": architecture(args.size)},
                         total.seconds())


if __name__ == "__main__":
    main()
