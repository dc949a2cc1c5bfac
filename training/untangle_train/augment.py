"""Photometric augmentation of the paper (colour jitter, Gaussian noise, slight blur), batched
on the training device. Nothing geometric here: every label depends on the image geometry
(left/right ends, the oracle's pull/hold, grasp angles), and the generator already renders
rotated and mirrored views with labels that stay right. The one geometric transform that keeps
HULK's labels right, a top-to-bottom mirror, is HULK's own (`hulk.flip_vertically`).
"""

import math

import torch
import torch.nn.functional as F

# RGB -> YIQ; a hue shift is a rotation of the (I, Q) chroma plane.
_YIQ = torch.tensor([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322], [0.211, -0.523, 0.312]])
_LUMA = _YIQ[0]


def photometric(x, strength=1.0):
    """x: float pixels in [0, 1], [B, 3, H, W] -> augmented copy, clamped to [0, 1].

    Per image: brightness x[0.75, 1.25], contrast x[0.75, 1.25] about the mean grey, saturation
    x[0.7, 1.3], hue rotation up to 0.05 turn, half of the images a 3 x 3 box blur mixed in with
    a random weight, Gaussian noise of sigma up to 0.03. `strength` scales every range (0 =
    identity). The colour steps are linear, so they are applied as one 3 x 3 matrix per image.
    """
    b, dev, s = x.shape[0], x.device, strength

    def u(lo, hi):
        return torch.empty(b, device=dev).uniform_(lo, hi)

    bright, contrast, sat = u(1 - 0.25 * s, 1 + 0.25 * s), u(1 - 0.25 * s, 1 + 0.25 * s), u(1 - 0.3 * s, 1 + 0.3 * s)
    hue = u(-0.05 * s, 0.05 * s) * 2 * math.pi
    yiq, luma, eye = _YIQ.to(dev), _LUMA.to(dev), torch.eye(3, device=dev)
    saturate = sat[:, None, None] * eye + (1 - sat)[:, None, None] * luma[None, None, :]
    rotate = torch.zeros(b, 3, 3, device=dev)
    rotate[:, 0, 0] = 1
    rotate[:, 1, 1], rotate[:, 1, 2] = torch.cos(hue), -torch.sin(hue)
    rotate[:, 2, 1], rotate[:, 2, 2] = torch.sin(hue), torch.cos(hue)
    colour = torch.linalg.inv(yiq) @ rotate @ yiq @ saturate
    grey_mean = bright * (x.mean(dim=(2, 3)) @ luma)
    # colour(contrast * (bright * x - mean) + mean), with colour @ (1, 1, 1) = its row sums
    y = torch.bmm((contrast * bright)[:, None, None] * colour, x.flatten(2)).view_as(x)
    y = y + ((1 - contrast) * grey_mean)[:, None, None, None] * colour.sum(dim=2)[:, :, None, None]

    blur = torch.rand(b, device=dev) < 0.5
    if blur.any():
        blurred = F.avg_pool2d(F.pad(y[blur], (1, 1, 1, 1), mode="replicate"), 3, stride=1)
        w = torch.rand(int(blur.sum()), 1, 1, 1, device=dev) * s
        y[blur] = y[blur] + w * (blurred - y[blur])

    y = y + torch.randn_like(y) * u(0, 0.03 * s)[:, None, None, None]
    return y.clamp(0.0, 1.0)
