"""The metrics file of one trained model (its card is rendered from it), written after the
export and the ONNX evaluation; a failed PyTorch-vs-ONNX check fails the run after writing it."""

import math
import shlex
from pathlib import Path

from . import cards
from .common import count_gflops, write_json
from .data import find_manifest
from .export import file_info, io_spec, session, timings


REPO_ROOT = Path(__file__).resolve().parents[2]


def repo_relative(text):
    """A path inside the repository as the repository names it (shipped cards and metrics name
    no machine's paths); any other argument or path unchanged."""
    p = Path(str(text))
    if not p.is_absolute():
        return str(text)
    try:
        return str(p.resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(text)


def target(label, value, op, threshold, unit=""):
    """One issue target beside its measured value; NaN (nothing measured) counts as missed."""
    ok = value is not None and math.isfinite(value)
    met = ok and (value <= threshold if op == "<=" else value >= threshold)
    return {"metric": label, "value": value, "target": f"{op} {threshold}{unit}", "met": bool(met)}


def data_info(data_dir, n_train, n_val, n_select):
    """What a model was trained on: `n_select` examples of the split its epoch was chosen on
    (train["selected_on"]), `n_val` held-out ones of its figures."""
    return {"dir": repo_relative(data_dir), "train_count": n_train, "val_count": n_val,
            "select_count": n_select, "manifest": find_manifest(data_dir)}


def finish(name, argv, out_dir, model_cpu, example, data, train, evaluation, check, targets, interface,
           total_wall_s, batches=(1,)):
    """Assemble, write `<name>_metrics.json` and `<name>.md`; raise if the check failed."""
    onnx_path = out_dir / f"{name}.onnx"
    metrics = {
        "model": name,
        "command": f"python -m untangle_train.{name} " + shlex.join(repo_relative(a) for a in argv),
        "total_wall_s": total_wall_s,
        "data": data,
        "train": train,
        "gflops_per_call": count_gflops(model_cpu, example),
        "ort_ms": timings(onnx_path, tuple(example.shape[1:]), batches),
        "onnx": file_info(onnx_path),
        "io": io_spec(session(onnx_path, 1)),
        "interface": interface,
        "check": check,
        "eval": evaluation,
        "targets": targets,
    }
    path = out_dir / f"{name}_metrics.json"
    write_json(path, metrics)
    cards.write_card(path)
    if not check["passed"]:
        raise RuntimeError(f"{name}: the ONNX model disagrees with PyTorch, see {path}: {check}")
    return metrics
