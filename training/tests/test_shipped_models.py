"""The models shipped in models/: each loads in ONNX Runtime with its documented interface, its
card records a passed PyTorch-vs-ONNX check, and the folder stays within its 40 MB budget."""

import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

MODELS = Path(__file__).resolve().parents[2] / "models"
INTERFACES = {
    "hulk": ({"image": ["N", 3, 480, 640]}, {"heatmaps": ["N", 4, 480, 640]}),
    "loki": ({"crop": ["N", 3, 60, 60]}, {"angle": ["N", 2], "offset_heatmap": ["N", 1, 60, 60]}),
    "spiderman": ({"image": ["N", 3, 480, 640]}, {"score": ["N"]}),
}


@pytest.mark.parametrize("name", sorted(INTERFACES))
def test_shipped_model_interface_and_check(name):
    sess = ort.InferenceSession(str(MODELS / f"{name}.onnx"), providers=["CPUExecutionProvider"])
    inputs, outputs = INTERFACES[name]
    assert {i.name: i.shape for i in sess.get_inputs()} == inputs
    assert {o.name: o.shape for o in sess.get_outputs()} == outputs
    feed = {k: np.zeros([2] + v[1:], np.float32) for k, v in inputs.items()}
    for out in sess.run(None, feed):
        assert out.shape[0] == 2 and np.isfinite(out).all()
    metrics = json.loads((MODELS / f"{name}_metrics.json").read_text())
    assert metrics["check"]["passed"]
    card = (MODELS / f"{name}.md").read_text()
    assert "Held-out metrics" in card and metrics["onnx"]["sha256"] in card


def test_models_folder_within_budget():
    total = sum(p.stat().st_size for p in MODELS.rglob("*") if p.is_file())
    assert total <= 40 * 2**20, f"models/ holds {total / 2**20:.1f} MB"
    assert (MODELS / "spiderman_ref.png").is_file()


@pytest.mark.parametrize("name", sorted(INTERFACES))
def test_shipped_cards_name_no_machine_paths(name):
    # A card travels with the repository: its dataset and command name repository paths.
    for f in (f"{name}.md", f"{name}_metrics.json"):
        text = (MODELS / f).read_text()
        assert "/work/" not in text and "/root/" not in text and "/home/" not in text, f


@pytest.mark.parametrize("name", sorted(INTERFACES))
def test_shipped_checkpoint_names_no_machine_path(name):
    import torch

    args = torch.load(MODELS / f"{name}.pt", map_location="cpu")["args"]
    for key in ("data", "out", "init"):
        value = args.get(key)
        assert value is None or not Path(value).is_absolute(), f"{name}.pt {key}={value}"
