"""untangle_train.reference on two fixture frames with the shipped models: the JSON schema,
angles in [0, 180), refined = top_left + point_in_crop, the density pairs, and the crop
convention (Rust's round, clamped into the frame) on its own."""

import json
from pathlib import Path

import numpy as np
import pytest

from untangle_train import fixtures, reference

MODELS = Path(__file__).resolve().parents[2] / "models"
LOKI_KEYS = {"coarse", "top_left", "point_in_crop", "refined", "offset", "angle_deg", "confidence"}


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    frames = tmp_path_factory.mktemp("frames")
    for k in range(2):
        img, _, _ = fixtures._frame(np.random.default_rng(100 + k), 8)
        img.save(frames / f"frame_{k:02d}.png")
    out = tmp_path_factory.mktemp("out") / "reference.json"
    reference.main(["--models", str(MODELS), "--frames", str(frames), "--out", str(out), "--threads", "2"])
    return json.loads(out.read_text())


def test_schema(result):
    assert set(result) == {"keypoints", "threads", "frames", "ref_score", "pairs", "vs_ref"}
    assert result["keypoints"] == ["left_end", "right_end", "pull", "hold"]
    assert [f["name"] for f in result["frames"]] == ["frame_00.png", "frame_01.png"]
    for f in result["frames"]:
        assert set(f) == {"name", "hulk", "loki", "score"}
        assert len(f["hulk"]["points"]) == 4 and all(len(p) == 2 for p in f["hulk"]["points"])
        assert len(f["hulk"]["confidence"]) == 4
        assert all(0.0 <= c <= 1.0 for c in f["hulk"]["confidence"])
        assert len(f["loki"]) == 4
        for k, item in enumerate(f["loki"]):
            assert set(item) == LOKI_KEYS
            assert item["coarse"] == f["hulk"]["points"][k]
            assert all(isinstance(v, int) for v in item["top_left"])
            assert 0.0 <= item["confidence"] <= 1.0
        assert isinstance(f["score"], float)
    assert isinstance(result["ref_score"], float)


def test_loki_geometry(result):
    for f in result["frames"]:
        for item in f["loki"]:
            assert 0.0 <= item["angle_deg"] < 180.0
            (x0, y0), (cx, cy) = item["top_left"], item["point_in_crop"]
            assert item["refined"] == [x0 + cx, y0 + cy]
            assert item["offset"] == [item["refined"][0] - item["coarse"][0],
                                      item["refined"][1] - item["coarse"][1]]
            assert 0.0 <= cx <= 60.0 and 0.0 <= cy <= 60.0
            assert (x0, y0) == reference.crop_top_left(item["coarse"])


def test_density_pairs(result):
    scores = [f["score"] for f in result["frames"]]
    assert [(p["i"], p["j"]) for p in result["pairs"]] == [(0, 1)]
    for p in result["pairs"]:
        assert 0.0 <= p["probability"] <= 1.0
        assert p["first_denser"] == (scores[p["i"]] > scores[p["j"]])
    assert [v["i"] for v in result["vs_ref"]] == [0, 1]
    for v in result["vs_ref"]:
        assert v["first_denser"] == (scores[v["i"]] > result["ref_score"])


def test_crop_clamp_and_rounding():
    # near the bottom-left border: x0 = round(-28) clamps to 0, y0 = round(440) to 480 - 60
    assert reference.crop_top_left((2.0, 470.0)) == (0, 420)
    frame = np.zeros((480, 640, 3), np.uint8)
    assert reference.crop(frame, reference.crop_top_left((2.0, 470.0))).shape == (60, 60, 3)
    assert reference.crop_top_left((639.9, 0.1)) == (580, 0)
    # halves round away from zero as Rust's f64::round, not to even as Python's round
    assert reference.crop_top_left((32.5, 60.5)) == (3, 31)
    assert reference.crop_top_left((32.49, 60.51)) == (2, 31)


def test_sigmoid():
    assert reference.sigmoid(0.0) == 0.5
    assert reference.sigmoid(-1000.0) == 0.0 and reference.sigmoid(1000.0) == 1.0
    assert abs(reference.sigmoid(2.0) + reference.sigmoid(-2.0) - 1.0) < 1e-15
