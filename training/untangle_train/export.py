"""ONNX export, the PyTorch-vs-ONNX Runtime check, ORT sessions and ORT timing.

Export: opset 17 through the TorchScript exporter (dynamo=False; it folds BatchNorm into the
convolutions and needs no tracing of Python control flow), batch axis dynamic and named N.
The check runs the same held-out inputs through both and requires every output's max
|difference| below 1e-3 of that output's range, and identical decoded values (see the module
comparers); a decode that differs only because two cells were tied within that numerical
difference is counted as a tie, not a failure.
"""

import hashlib
import time
import warnings
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch

OPSET = 17
REL_TOL = 1e-3


def export_onnx(model, example, path, input_name, output_names):
    """Write `model` (eval mode, CPU) to `path` and validate it with onnx.checker."""
    model = model.eval().cpu()
    names = [input_name, *output_names]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (example.cpu(),), str(path), input_names=[input_name],
                          output_names=list(output_names), dynamic_axes={n: {0: "N"} for n in names},
                          opset_version=OPSET, dynamo=False, do_constant_folding=True)
    onnx.checker.check_model(onnx.load(str(path)))


def file_info(path):
    data = Path(path).read_bytes()
    return {"file": Path(path).name, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def session(path, threads):
    """CPU session as the Rust side runs it: `threads` intra-op, 1 inter-op, sequential."""
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def io_spec(sess):
    """Names, shapes and element types of a session's inputs and outputs."""
    def rows(args):
        return [{"name": a.name, "shape": [d if isinstance(d, int) else str(d) for d in a.shape], "type": a.type}
                for a in args]
    return {"inputs": rows(sess.get_inputs()), "outputs": rows(sess.get_outputs())}


def time_ort(path, sample_shape, threads, batch, warmup=3, runs=10):
    """Median wall time in ms of one sequential run of `batch` inputs, after `warmup` runs."""
    sess = session(path, threads)
    name = sess.get_inputs()[0].name
    x = np.random.default_rng(0).standard_normal((batch, *sample_shape)).astype(np.float32)
    for _ in range(warmup):
        sess.run(None, {name: x})
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        sess.run(None, {name: x})
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def timings(path, sample_shape, batches=(1,)):
    """{"threads_1": {"batch_1": ms, ...}, "threads_2": {...}}."""
    return {f"threads_{t}": {f"batch_{b}": time_ort(path, sample_shape, t, b) for b in batches} for t in (1, 2)}


def run_both(model, sess, x):
    """The same float32 batch through the PyTorch model (CPU, eval) and the ORT session:
    two dicts output name -> numpy array."""
    names = [o.name for o in sess.get_outputs()]
    with torch.no_grad():
        t = model(torch.from_numpy(x))
    t = t if isinstance(t, tuple) else (t,)
    o = sess.run(names, {sess.get_inputs()[0].name: x})
    return dict(zip(names, (v.numpy() for v in t))), dict(zip(names, o))


class OutputDiff:
    """Running max |torch - ORT| and range of the torch values, per output."""

    def __init__(self):
        self.stats = {}

    def update(self, t_outs, o_outs):
        for name, t in t_outs.items():
            d = float(np.abs(t - o_outs[name]).max())
            s = self.stats.setdefault(name, {"max_abs_diff": 0.0, "min": np.inf, "max": -np.inf})
            s["max_abs_diff"] = max(s["max_abs_diff"], d)
            s["min"], s["max"] = min(s["min"], float(t.min())), max(s["max"], float(t.max()))

    def result(self):
        out = {}
        for name, s in self.stats.items():
            rng = max(s["max"] - s["min"], 1e-12)
            rel = s["max_abs_diff"] / rng
            out[name] = {"max_abs_diff": s["max_abs_diff"], "range": rng, "relative": rel, "passed": rel < REL_TOL}
        return out


def compare_heatmap_decodes(t_maps, o_maps, t_points, o_points, counts, tol_px=0.01):
    """Update `counts` (identical / ties / differ / max_px) for one sample's decoded maps [C, H, W].

    A channel whose points differ by more than tol_px is a tie when the torch logit at ORT's
    argmax is within twice this map's max |torch - ORT| of the torch maximum."""
    for k in range(t_maps.shape[0]):
        dist = float(np.hypot(*(t_points[k] - o_points[k])))
        if dist <= tol_px:
            counts["identical"] += 1
            counts["max_px"] = max(counts["max_px"], dist)
            continue
        tm = t_maps[k]
        gap = tm.max() - tm.flat[int(np.argmax(o_maps[k]))]
        noise = np.abs(tm - o_maps[k]).max()
        counts["ties" if gap <= 2 * noise else "differ"] += 1


def new_decode_counts():
    return {"identical": 0, "ties": 0, "differ": 0, "max_px": 0.0}
