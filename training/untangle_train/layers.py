"""Building blocks of the three networks: plain ops that every ONNX runtime handles (Conv,
BatchNorm folded at export, ReLU, bilinear Resize)."""

import torch.nn as nn
import torch.nn.functional as F


def conv_bn(cin, cout, stride=1, dilation=1):
    """3 x 3 convolution, BatchNorm, ReLU; 'same' padding for any dilation."""
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class Residual(nn.Module):
    """Two dilated 3 x 3 convolutions with an identity skip: widens the receptive field at the
    coarsest level without more striding."""

    def __init__(self, c, dilation):
        super().__init__()
        self.a = conv_bn(c, c, dilation=dilation)
        self.b = nn.Sequential(nn.Conv2d(c, c, 3, padding=dilation, dilation=dilation, bias=False), nn.BatchNorm2d(c))

    def forward(self, x):
        return F.relu(x + self.b(self.a(x)))


def up2(x):
    """Bilinear x2 upsampling (align_corners=False), the decoders' only resize."""
    return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
