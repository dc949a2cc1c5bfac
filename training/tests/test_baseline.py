"""untangle_train.baseline at reduced input sizes (nothing exported): output shapes, the
dilated trunks keep output stride 8 (the plain one 32), and the trunk is ResNet-34's."""

import pytest
import torch

from untangle_train import baseline

RESNET34_TRUNK_PARAMS = 21_284_672  # torchvision resnet34 (21,797,672) without its fc layer


@pytest.fixture(autouse=True)
def threads():
    torch.set_num_threads(2)


def test_hulk_shapes_and_stride():
    model = baseline.build("hulk_resnet34")
    x = torch.zeros(1, 3, 96, 128)
    with torch.no_grad():
        assert model.features(x).shape == (1, 512, 12, 16)
        assert model(x).shape == (1, 4, 96, 128)
    assert model.trunk.stride == 8


def test_loki_shapes_and_stride():
    model = baseline.build("loki_resnet34")
    x = torch.randn(2, 3, 40, 40)
    with torch.no_grad():
        assert model.features(x).shape == (2, 512, 5, 5)
        heat, angle = model(x)
    assert heat.shape == (2, 1, 40, 40) and angle.shape == (2, 1)
    assert torch.isfinite(heat).all() and torch.isfinite(angle).all()


def test_spiderman_shapes_and_stride():
    model = baseline.build("spiderman_resnet34")
    x = torch.randn(2, 6, 96, 128)
    with torch.no_grad():
        assert model.features(x).shape == (2, 512, 3, 4)
        assert model(x).shape == (2, 1)
    assert model.trunk.stride == 32


def test_resnet34_trunk():
    plain, dilated = baseline.ResNet34(3), baseline.ResNet34(3, dilated=True)
    assert baseline.parameter_count(plain) == RESNET34_TRUNK_PARAMS
    assert baseline.parameter_count(dilated) == RESNET34_TRUNK_PARAMS  # dilation adds no weights
    assert [len(s) for s in (plain.layer1, plain.layer2, plain.layer3, plain.layer4)] == [3, 4, 6, 3]
    assert dilated.layer3[0].conv1.stride == (1, 1) and dilated.layer3[0].conv1.dilation == (2, 2)
    assert dilated.layer4[-1].conv2.dilation == (4, 4)
    six = baseline.ResNet34(6)
    assert baseline.parameter_count(six) == RESNET34_TRUNK_PARAMS + 64 * 3 * 7 * 7


def test_seeded():
    a, b = baseline.build("loki_resnet34"), baseline.build("loki_resnet34")
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))
