"""HULK's candidate sizes against its budget: for each size in `hulk.SIZES`, the parameters and
GFLOPs per frame, and the ONNX Runtime time per frame at the perception threads (median of
repeated runs) in float32 and, statically quantised to int8 QDQ, in int8. Calibration frames are
the dataset's train frames when --data is given (random frames otherwise: timing only).
Accuracy needs training: a trained candidate's card records it.

    python -m untangle_train.candidates --out runs/candidates [--data data/hulk] [--threads 2]
"""

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
from onnxruntime.quantization import (CalibrationDataReader, QuantFormat, QuantType,
                                      quantize_static)
from onnxruntime.quantization.shape_inference import quant_pre_process

from .common import FRAME_H, FRAME_W, count_gflops, preprocess
from .data import hulk_frame, hulk_items
from .export import export_onnx
from .hulk import SIZES, Hulk


class Frames(CalibrationDataReader):
    """The calibration frames, one at a time, as the model's input."""

    def __init__(self, frames):
        self.frames = iter(frames)

    def get_next(self):
        f = next(self.frames, None)
        return None if f is None else {"image": f}


def calibration_frames(data, n):
    if data is None:
        rng = np.random.default_rng(0)
        return [preprocess(rng.integers(0, 256, (1, FRAME_H, FRAME_W, 3), dtype=np.uint8)) for _ in range(n)]
    train, _ = hulk_items(data)
    step = max(1, len(train) // n)
    return [preprocess(hulk_frame(it, [0, 1, 2, 3])[0][None]) for it in train[::step][:n]]


def quantize_int8(fp32_path, int8_path, frames):
    """Static int8 QDQ quantisation (per-channel weights), calibrated on `frames`, after ONNX
    Runtime's pre-processing (shape inference, BatchNorm folded into the convolutions)."""
    prepared = Path(int8_path).with_suffix(".prepared.onnx")
    quant_pre_process(str(fp32_path), str(prepared), skip_symbolic_shape=True)
    quantize_static(str(prepared), str(int8_path), Frames(frames), quant_format=QuantFormat.QDQ,
                    per_channel=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8)
    prepared.unlink()


def time_ms(path, threads, frame, runs):
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    for _ in range(3):
        sess.run(None, {"image": frame})
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        sess.run(None, {"image": frame})
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--data", default=None, help="HULK dataset dir for calibration frames")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--calibration", type=int, default=32)
    p.add_argument("--sizes", default=",".join(SIZES))
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    frames = calibration_frames(args.data, args.calibration)
    rows = []
    for size in args.sizes.split(","):
        torch.manual_seed(0)
        model = Hulk(size).eval()
        example = torch.zeros(1, 3, FRAME_H, FRAME_W)
        fp32 = out / f"hulk_{size}.onnx"
        export_onnx(model, example, fp32, "image", ["heatmaps"])
        int8 = out / f"hulk_{size}_int8.onnx"
        quantize_int8(fp32, int8, frames)
        row = {"size": size, "params": sum(q.numel() for q in model.parameters()),
               "gflops": count_gflops(model, example),
               "fp32_ms": time_ms(fp32, args.threads, frames[0], args.runs),
               "int8_ms": time_ms(int8, args.threads, frames[0], args.runs)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    (out / "candidates.json").write_text(json.dumps(rows, indent=2) + "\n")
    print("| size | parameters | GFLOPs | fp32 ms | int8 QDQ ms |\n|---|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['size']} | {r['params']:,} | {r['gflops']:.3f} | {r['fp32_ms']:.1f} | {r['int8_ms']:.1f} |")
    return rows


if __name__ == "__main__":
    main()
