"""Model cards: one Markdown file per model (`hulk.md`, ...) next to its .onnx, rendered only
from its metrics JSON, so a card never says more than was measured.

    python -m untangle_train.cards MODELS_DIR     # re-render every card in MODELS_DIR
"""

import json
import sys
from pathlib import Path

from .common import read_json

TITLES = {"hulk": "HULK keypoints", "loki": "LOKI grasp refinement", "spiderman": "SPiDERMan density"}
PREPROCESSING = ("RGB uint8, HWC -> float32 NCHW, value = (pixel / 255 - 0.5) / 0.25 for every "
                 "channel (`common.preprocess`).")


def _fmt(v):
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows]
    return lines


def render(m):
    """The card of one metrics dict, as Markdown text."""
    name = m["model"]
    d, tr, ck = m["data"], m["train"], m["check"]
    last = tr["history"][-1] if tr["history"] else {}
    out = [f"# {TITLES.get(name, name)}: `{m['onnx']['file']}`", ""]

    out += ["## Data", "", f"- dataset: `{d['dir']}`, {d['train_count']} train / {d['val_count']} val"
            + (f" / {d['select_count']} select" if "select_count" in d else "") + " examples"]
    if d.get("manifest"):
        for k, v in d["manifest"].items():
            rows = v.items() if isinstance(v, dict) else [(None, v)]
            for sub, val in rows:
                key = f"{k}.{sub}" if sub is not None else k
                out.append(f"- manifest `{key}`: `{json.dumps(val)[:300]}`")
    else:
        out.append("- no manifest.json found next to the dataset")

    out += ["", "## Training", "", f"- command: `{m['command']}`",
            f"- device {tr['device']}, seed {tr['seed']}, {tr['threads']} threads, batch {tr['batch_size']}",
            f"- {tr['epochs_run']} epochs run ({tr['steps']} steps, stopped by {tr['stopped_by']}), "
            f"training {tr['wall_s'] / 60:.1f} min, whole run {m['total_wall_s'] / 60:.1f} min",
            f"- last epoch: " + ", ".join(f"{k} {_fmt(v)}" for k, v in last.items() if k.endswith("loss"))]
    if tr.get("augmentation"):
        out.append(f"- augmentation: {tr['augmentation']}")
    if tr.get("best_epoch") is not None:
        kept = next((h for h in tr["history"] if h["epoch"] == tr["best_epoch"]), {})
        on = tr.get("selected_on", "val")
        where = (f"on the `select` split ({d.get('select_count', '?')} examples of seeds kept apart "
                 "from both the training and the held-out seeds)" if on == "select" else
                 "on the `val` split: the held-out figures below chose the epoch, so they flatter it")
        out.append(f"- kept: epoch {tr['best_epoch']} (0: the checkpoint fine-tuned from), best by "
                   f"{tr.get('selected_by')} {where}: " + ", ".join(
                       f"{k} {_fmt(v)}" for k, v in kept.items() if k.startswith("val") or k == "select"))

    out += ["", "## Held-out metrics (val split, through the exported ONNX model in ONNX Runtime)", ""]
    out += _table(["metric", "value", "target", "met"],
                  [[t["metric"], t["value"], t["target"], "met" if t["met"] else "missed"] for t in m["targets"]])
    varied = m["eval"].get("varied_look")
    if varied:
        out += ["", "The same held-out states in the varied look (`val_varied`: light, white balance, foam, "
                "camera pose within the registration's error, blur, sensor noise; reported, never selected on):", ""]
        out += _table(["metric", "value", "target", "met"],
                      [[t["metric"], t["value"], t["target"], "met" if t["met"] else "missed"]
                       for t in varied["targets"]])
    out += ["", "All measured values:", ""]
    out += [f"- {k}: {_fmt(v) if not isinstance(v, dict) else json.dumps(v)}" for k, v in m["eval"].items()
            if k != "varied_look"]
    if varied:
        out += [f"- varied look, {k}: {_fmt(v) if not isinstance(v, dict) else json.dumps(v)}"
                for k, v in varied.items() if k != "targets"]

    out += ["", "## Interface", ""]
    for kind in ("inputs", "outputs"):
        for io in m["io"][kind]:
            out.append(f"- {kind[:-1]} `{io['name']}`: {io['type']} {io['shape']}")
    out += [f"- {k}: {v}" for k, v in m["interface"].items()]
    out += [f"- preprocessing: {PREPROCESSING}", ""]

    out += ["## Compute and file", "", f"- {m['gflops_per_call']:.4f} GFLOPs per sample "
            "(2 x multiply-adds of Conv / Linear layers)"]
    out += [f"- ONNX Runtime CPU, sequential, inter-op 1, median of 10 runs after 3 warm-ups:"]
    for threads, by_batch in m["ort_ms"].items():
        out.append(f"  - {threads.replace('_', ' ')}: " + ", ".join(
            f"{b.replace('_', ' ')} {ms:.2f} ms" for b, ms in by_batch.items()))
    out += [f"- `{m['onnx']['file']}`: {m['onnx']['bytes']} bytes, sha256 `{m['onnx']['sha256']}`", ""]

    out += ["## PyTorch vs ONNX Runtime check", "", f"- passed: {_fmt(ck['passed'])}"]
    for oname, s in ck["outputs"].items():
        out.append(f"- `{oname}`: max |diff| {s['max_abs_diff']:.3g} over range {s['range']:.3g} "
                   f"(relative {s['relative']:.3g}, limit 1e-3)")
    out += [f"- {k}: {json.dumps(v)}" for k, v in ck.items() if k not in ("passed", "outputs")]
    return "\n".join(out) + "\n"


def write_card(metrics_path):
    metrics_path = Path(metrics_path)
    m = read_json(metrics_path)
    path = metrics_path.parent / f"{m['model']}.md"
    path.write_text(render(m))
    return path


def main(argv=None):
    models_dir = Path((sys.argv[1:] if argv is None else argv)[0])
    for p in sorted(models_dir.glob("*_metrics.json")):
        print(write_card(p))


if __name__ == "__main__":
    main()
