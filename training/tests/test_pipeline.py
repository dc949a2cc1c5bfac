"""The training package end to end on a tiny fixture dataset (train_all --smoke: export, ONNX
Runtime load, PyTorch-vs-ONNX check, cards), and unit tests of the pieces the Rust side mirrors:
preprocessing, heatmap and angle decoding, the authors'-layout reader, NaN masking."""

import numpy as np
import onnxruntime as ort
import pytest
import torch
from PIL import Image

from untangle_train import fixtures, train_all
from untangle_train.common import (angle_error_deg, decode_angle, decode_heatmaps, keep_freed_memory,
                                   preprocess, read_json)
from untangle_train.data import hulk_frame, hulk_items, load_hulk_pooled, pooled_mean, selection_dir
from untangle_train.hulk import flip_vertically, hulk_loss

SPECS = {
    "hulk": ({"image": ["N", 3, 480, 640]}, {"heatmaps": ["N", 4, 480, 640]}),
    "loki": ({"crop": ["N", 3, 60, 60]}, {"angle": ["N", 2], "offset_heatmap": ["N", 1, 60, 60]}),
    "spiderman": ({"image": ["N", 3, 480, 640]}, {"score": ["N"]}),
}


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    data = fixtures.write_dataset(tmp_path_factory.mktemp("data"))
    out = tmp_path_factory.mktemp("models")
    train_all.main(["--data", str(data), "--out", str(out), "--smoke"])
    return out


@pytest.mark.parametrize("name", sorted(SPECS))
def test_onnx_interface(models, name):
    inputs, outputs = SPECS[name]
    sess = ort.InferenceSession(str(models / f"{name}.onnx"), providers=["CPUExecutionProvider"])
    assert {i.name: i.shape for i in sess.get_inputs()} == inputs
    assert {o.name: o.shape for o in sess.get_outputs()} == outputs
    (in_name, in_shape), = inputs.items()
    result = sess.run(None, {in_name: np.zeros([2, *in_shape[1:]], dtype=np.float32)})
    for got, shape in zip(result, outputs.values()):
        assert list(got.shape) == [2, *shape[1:]]


@pytest.mark.parametrize("name", sorted(SPECS))
def test_check_passed_and_card_written(models, name):
    m = read_json(models / f"{name}_metrics.json")
    assert m["check"]["passed"]
    assert all(o["relative"] < 1e-3 for o in m["check"]["outputs"].values())
    card = (models / f"{name}.md").read_text()
    assert m["onnx"]["sha256"] in card
    assert f"{m['gflops_per_call']:.4f} GFLOPs" in card
    for t in m["targets"]:
        assert t["metric"] in card and t["target"] in card


@pytest.mark.parametrize("name", sorted(SPECS))
def test_the_epoch_is_chosen_on_the_select_split_and_the_card_says_so(models, name):
    m = read_json(models / f"{name}_metrics.json")
    assert m["train"]["selected_on"] == "select"
    assert m["data"]["select_count"] > 0
    assert "on the `select` split" in (models / f"{name}.md").read_text()


def test_a_dataset_without_a_select_split_selects_on_val(tmp_path):
    data = tmp_path / "data"
    (data / "val").mkdir(parents=True)
    assert selection_dir(data) == (data / "val", "val")
    (data / "select").mkdir()
    assert selection_dir(data) == (data / "select", "select")


def test_models_small_and_reference_shipped(models):
    assert sum((models / f"{n}.onnx").stat().st_size for n in SPECS) < 40e6
    assert (models / "spiderman_ref.png").is_file()
    assert read_json(models / "spiderman_metrics.json")["eval"]["ref_score"] is not None


def test_preprocess_known_pixels():
    rgb = np.array([[[0, 51, 255]]], dtype=np.uint8)
    x = preprocess(rgb)
    assert x.shape == (3, 1, 1) and x.dtype == np.float32
    np.testing.assert_allclose(x[:, 0, 0], [-2.0, -1.2, 2.0], atol=1e-6)


@pytest.mark.parametrize("w, h, r, point, min_conf", [(640, 480, 4, (100.3, 200.7), 0.9),
                                                     (60, 60, 1, (31.2, 28.9), 0.4)])
def test_decode_subpixel_gaussian(w, h, r, point, min_conf):
    xs, ys = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    logits = -((xs - point[0]) ** 2 + (ys - point[1]) ** 2) / (2 * 1.2 ** 2)
    pts, conf = decode_heatmaps(logits[None].astype(np.float32), r)
    assert np.hypot(*(pts[0] - point)) < 0.1
    assert min_conf < conf[0] <= 1.0


def test_angle_decode_wraps():
    theta = np.radians([179.0, 1.0]) * 2
    decoded = decode_angle(np.stack([np.cos(theta), np.sin(theta)], axis=1) * 3.0)
    np.testing.assert_allclose(decoded, [179.0, 1.0], atol=1e-9)
    assert angle_error_deg(decoded[0], decoded[1]) == pytest.approx(2.0)


def test_authors_layout_resized_and_reordered(tmp_path):
    (tmp_path / "images").mkdir()
    (tmp_path / "keypoints").mkdir()
    Image.new("RGB", (320, 240), (10, 200, 30)).save(tmp_path / "images" / "00000.jpg")
    kp = np.array([[10, 20], [30, 40], [50, 60], [70, 80]], dtype=np.float32)
    np.save(tmp_path / "keypoints" / "00000.npy", kp)
    train, val = hulk_items(tmp_path)
    assert len(train) == 1 and not val
    rgb, got = hulk_frame(train[0], order=[1, 0, 2, 3])
    assert rgb.shape == (480, 640, 3)
    np.testing.assert_allclose(got, kp[[1, 0, 2, 3]] * 2.0)


def test_nan_keypoints_masked():
    logits = torch.randn(1, 4, 120, 160, requires_grad=True)
    kp = torch.tensor([[[100.0, 80.0], [500.0, 300.0], [float("nan")] * 2, [320.0, 240.0]]])
    loss = hulk_loss(lambda x: logits, torch.zeros(1, 3, 240, 320), kp, augment=False)
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(logits.grad).all()
    assert logits.grad[0, 2].abs().max() == 0
    keep = [0, 1, 3]
    alone = hulk_loss(lambda x: logits[:, keep], torch.zeros(1, 3, 240, 320), kp[:, keep], augment=False)
    assert loss.item() == pytest.approx(alone.item(), rel=1e-6)


def test_pooled_mean_is_the_rounded_average_pool():
    rgb = np.random.default_rng(3).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    pooled = torch.nn.functional.avg_pool2d(torch.from_numpy(rgb).permute(2, 0, 1).double(), 2)
    got = pooled_mean(rgb, 2)
    assert got.dtype == np.uint8 and got.shape == (3, 240, 320)
    assert np.abs(got.astype(np.float64) - pooled.numpy()).max() <= 0.5


def test_loading_in_worker_processes_gives_the_same_arrays(tmp_path):
    (tmp_path / "images").mkdir()
    (tmp_path / "keypoints").mkdir()
    rng = np.random.default_rng(5)
    for n in range(5):
        Image.fromarray(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)).save(tmp_path / "images" / f"{n:05d}.png")
        np.save(tmp_path / "keypoints" / f"{n:05d}.npy", rng.uniform(0, 400, (4, 2)).astype(np.float32))
    train, held_out = hulk_items(tmp_path)
    items = train + held_out
    one, kp_one = load_hulk_pooled(items, [0, 1, 2, 3], workers=1)
    two, kp_two = load_hulk_pooled(items, [0, 1, 2, 3], workers=2)
    assert len(one) == 5
    np.testing.assert_array_equal(one, two)
    np.testing.assert_array_equal(kp_one, kp_two)


def test_a_vertical_flip_moves_the_keypoints_with_the_image():
    """A marker drawn at each keypoint is still under it after the flip; absent keypoints stay
    absent; an unflipped example is left as it was."""
    torch.manual_seed(0)
    n = 32
    kp = torch.tensor([[100.5, 61.0], [500.0, 301.0], [float("nan")] * 2, [320.0, 401.0]]).repeat(n, 1, 1)
    x = torch.zeros(n, 3, 240, 320)
    for j in (0, 1, 3):
        px, py = (kp[0, j] / 2).long()
        x[:, :, py, px] = 1.0
    fx, fkp = flip_vertically(x, kp)
    flipped = [k for k in range(n) if not torch.equal(fx[k], x[k])]
    assert 0 < len(flipped) < n
    for k in range(n):
        for j in (0, 1, 3):
            px, py = (fkp[k, j] / 2).long()
            assert fx[k, 0, py, px] == 1.0
        assert torch.isnan(fkp[k, 2]).all()
        if k not in flipped:
            np.testing.assert_array_equal(fkp[k].numpy(), kp[k].numpy())
        else:
            assert torch.equal(fx[k], x[k].flip(-2))
            assert fkp[k, 0, 1] == 480 - 61.0 and fkp[k, 0, 0] == 100.5


def test_the_allocator_keeps_freed_memory_on_glibc():
    """Both mallopt settings are taken (a wrong parameter code makes glibc refuse and this fail)."""
    import platform
    if platform.libc_ver()[0] != "glibc":
        pytest.skip("not glibc")
    assert keep_freed_memory()
